// Named built-in functions: the ten of the paper's Table 1 and the heart
// curve of its Figure 1.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "core/fields/expression.h"

namespace isoslice {

struct BuiltinFunction {
  std::string name;        ///< e.g. "torus".
  std::string expression;  ///< Its expression in the language of ExpressionField.
  std::string description; ///< One line: origin and shape.
  bool smooth = true;      ///< As marked in the paper's Table 1.
};

/// All built-ins, in a fixed order.
const std::vector<BuiltinFunction>& builtin_functions();

/// The built-in of that name, or nullptr.
const BuiltinFunction* find_builtin(std::string_view name);

/// A field from a user description: a built-in name, else an expression.
/// Throws InvalidInput (parse errors with their position).
std::unique_ptr<ExpressionField> make_expression_field(std::string_view name_or_expression);

}  // namespace isoslice
