// The named functions of the paper (Table 1 and the heart of Figure 1),
// written in the expression language so they share its compiler.
#include "core/fields/builtins.h"

#include <cctype>

namespace isoslice {

const std::vector<BuiltinFunction>& builtin_functions() {
  // Expressions transcribed from Table 1 of "Mesh slicing along isolines";
  // `smooth` is the table's smoothness column.
  static const std::vector<BuiltinFunction> functions = {
      {"ellipsoid", "(x/2)^4 + (y/2)^4 + (z/2)^4", "Table 1: ellipsoid", true},
      {"torus", "sqrt((8*x^2 + 8*z^2 - 2)^2 + 8*y^2)", "Table 1: torus", true},
      {"bean", "(x^2 + y^2 + z^2 - 1)^2 - z^2 - 2*x", "Table 1: bean", true},
      {"klein",
       "(x^2+y^2+z^2+2*y-1)*((x^2+y^2+z^2-2*y-1)^2-8*z^2)+16*x*z*(x^2+y^2+z^2-2*y-1)",
       "Table 1: Klein bottle", false},
      {"conic", "sqrt(x^2 + y^2) - z", "Table 1: conic", false},
      {"quatrefoil", "(x^2 + y^2)^3 - x^2*y^2", "Table 1: quatrefoil curve", false},
      {"mobius", "-y - 2*x*z + x^2*y - 2*x^2*z + y^3 - 2*y^2*z + y*z^2", "Table 1: Mobius",
       true},
      {"crosstorus", "(30*x^2 + 30*y^2 + 30*z^2 + 1)^2 - 16*(30*x^2 + 30*y^2)",
       "Table 1: cross torus", true},
      {"stellated", "(4*x^2 + 4*y^2 + 4*z^2)^2 - 3*(4*x^2 - 4*y^2)",
       "Table 1: stellated octahedron", true},
      {"star", "x^(2/3) + y^(2/3)", "Table 1: star (astroid-like, cusps)", false},
      // Not in Table 1; its isolines have cusps, like those marked non-smooth.
      {"heart", "(x^2 + y^2 - 1)^3 - x^2*y^3", "Figure 1: heart curve", false},
  };
  return functions;
}

namespace {

bool equals_ignoring_case(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(a[i])) !=
        std::tolower(static_cast<unsigned char>(b[i])))
      return false;
  return true;
}

std::string_view trim(std::string_view s) {
  auto space = [](char c) { return std::isspace(static_cast<unsigned char>(c)) != 0; };
  while (!s.empty() && space(s.front())) s.remove_prefix(1);
  while (!s.empty() && space(s.back())) s.remove_suffix(1);
  return s;
}

}  // namespace

const BuiltinFunction* find_builtin(std::string_view name) {
  for (const BuiltinFunction& f : builtin_functions())
    if (equals_ignoring_case(f.name, name)) return &f;
  return nullptr;
}

std::unique_ptr<ExpressionField> make_expression_field(std::string_view name_or_expression) {
  if (const BuiltinFunction* f = find_builtin(trim(name_or_expression)))
    return std::make_unique<ExpressionField>(f->expression, f->name);
  return std::make_unique<ExpressionField>(name_or_expression);
}

}  // namespace isoslice
