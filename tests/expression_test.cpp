// Tests of the expression language: parsing, values, exact gradients, batch
// semantics, thread safety and conservative interval bounds.
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <functional>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "core/errors.h"
#include "core/fields/builtins.h"
#include "core/fields/expression.h"
#include "tests/support/test_support.h"

namespace isoslice {
namespace {

struct Sample {
  double value;
  Vec3 gradient;
};

Sample eval_at(const Field& f, Vec3 p) {
  double v = 0;
  Vec3 g;
  f.evaluate(std::span<const Vec3>(&p, 1), {}, std::span<double>(&v, 1), std::span<Vec3>(&g, 1));
  return {v, g};
}

double value_of(std::string_view expr, Vec3 p = {}) { return eval_at(ExpressionField(expr), p).value; }

std::vector<Vec3> random_points(size_t n, double lo, double hi, unsigned seed) {
  return test::random_points<std::mt19937_64>({{lo, lo, lo}, {hi, hi, hi}}, n, seed);
}

bool same_bits(double a, double b) { return std::bit_cast<uint64_t>(a) == std::bit_cast<uint64_t>(b); }

// Central differences of f's value along each axis.
Vec3 numeric_gradient(const Field& f, Vec3 p, double h) {
  auto d = [&](Vec3 e) {
    return (eval_at(f, p + h * e).value - eval_at(f, p - h * e).value) / (2 * h);
  };
  return {d({1, 0, 0}), d({0, 1, 0}), d({0, 0, 1})};
}

void expect_gradient_matches(const Field& f, Vec3 p, const std::string& what) {
  const double h = 1e-6;
  Sample s = eval_at(f, p);
  Vec3 fd = numeric_gradient(f, p, h);
  const double tol = 1e-5 * (1 + norm(s.gradient)) + 1e-9 * (1 + std::fabs(s.value)) / h;
  EXPECT_NEAR(s.gradient.x, fd.x, tol) << what << " d/dx at " << p.x << "," << p.y << "," << p.z;
  EXPECT_NEAR(s.gradient.y, fd.y, tol) << what << " d/dy at " << p.x << "," << p.y << "," << p.z;
  EXPECT_NEAR(s.gradient.z, fd.z, tol) << what << " d/dz at " << p.x << "," << p.y << "," << p.z;
}

// Hand-written references for the built-ins.
double ref_builtin(const std::string& name, Vec3 p) {
  const double x = p.x, y = p.y, z = p.z;
  const double r2 = x * x + y * y + z * z;
  if (name == "ellipsoid") return std::pow(x / 2, 4) + std::pow(y / 2, 4) + std::pow(z / 2, 4);
  if (name == "torus") {
    double a = 8 * x * x + 8 * z * z - 2;
    return std::sqrt(a * a + 8 * y * y);
  }
  if (name == "bean") return (r2 - 1) * (r2 - 1) - z * z - 2 * x;
  if (name == "klein") {
    double b = r2 - 2 * y - 1;
    return (r2 + 2 * y - 1) * (b * b - 8 * z * z) + 16 * x * z * b;
  }
  if (name == "conic") return std::sqrt(x * x + y * y) - z;
  if (name == "quatrefoil") return std::pow(x * x + y * y, 3) - x * x * y * y;
  if (name == "mobius")
    return -y - 2 * x * z + x * x * y - 2 * x * x * z + y * y * y - 2 * y * y * z + y * z * z;
  if (name == "crosstorus") {
    double a = 30 * r2 + 1;
    return a * a - 16 * (30 * x * x + 30 * y * y);
  }
  if (name == "stellated") {
    double a = 4 * r2;
    return a * a - 3 * (4 * x * x - 4 * y * y);
  }
  if (name == "star") return std::cbrt(x * x) + std::cbrt(y * y);
  if (name == "heart") return std::pow(x * x + y * y - 1, 3) - x * x * y * y * y;
  ADD_FAILURE() << "no reference for " << name;
  return 0;
}

// Expressions exercising every function and operator; all defined and
// smooth on [-1, 1]^3 away from the kinks of abs/min/max.
const std::vector<std::string> kFunctionExpressions = {
    "sqrt(x^2 + y + 3)",
    "cbrt(x*y - z + 0.1)",
    "abs(x - 0.3*y)",
    "exp(x*y) - z",
    "log(x^2 + y^2 + 0.5)",
    "sin(2*x + y) * z",
    "cos(x*y*z + 1)",
    "tan(0.5*x + 0.2*y)",
    "min(x, y*z)",
    "max(x^2, y)",
    "pow(x^2 + 1, y)",
    "(x^2 + 1.5)^(y + z)",
    "x/(y^2 + 1) - 3/(z^2 + 2)",
    "2 - x*y/4 + z/3",
    "x^(5/3)*y",
    "x^(1/3) + y",
    "x^(2/3) - z",
    "(x + 2)^0.7 + y^3 - z^5",
    "x^-3 + y**4",
    "-x^2 + 2^x",
};

// Points at which an expression is treated as non-differentiable: arguments
// of abs/min/max/cusp terms near their kink.
bool near_kink(const std::string& expr, Vec3 p) {
  if (expr.find("abs") != std::string::npos && std::fabs(p.x - 0.3 * p.y) < 1e-3) return true;
  if (expr.find("min") != std::string::npos && std::fabs(p.x - p.y * p.z) < 1e-3) return true;
  if (expr.find("max") != std::string::npos && std::fabs(p.x * p.x - p.y) < 1e-3) return true;
  if (expr.find("x^(") != std::string::npos && std::fabs(p.x) < 1e-2) return true;
  if (expr.find("x^-3") != std::string::npos && std::fabs(p.x) < 0.1) return true;
  if (expr.find("cbrt") != std::string::npos && std::fabs(p.x * p.y - p.z + 0.1) < 1e-2) return true;
  return false;
}

// ---------------------------------------------------------------------------

TEST(Expression, EvaluatesArithmeticWithUsualPrecedence) {
  EXPECT_EQ(value_of("1 + 2*3"), 7);
  EXPECT_EQ(value_of("(1 + 2)*3"), 9);
  EXPECT_EQ(value_of("1 - 2 - 3"), -4);
  EXPECT_EQ(value_of("8/4/2"), 1);
  EXPECT_EQ(value_of("2*-3"), -6);
  EXPECT_EQ(value_of("2 - -3"), 5);
  EXPECT_EQ(value_of("+4"), 4);
  EXPECT_EQ(value_of("x*y + z", {2, 3, 4}), 10);
  EXPECT_EQ(value_of(" \t x \n+\r1 ", {2, 0, 0}), 3);
}

TEST(Expression, PowerIsRightAssociativeAndBindsTighterThanUnaryMinus) {
  EXPECT_EQ(value_of("2^3^2"), 512);
  EXPECT_EQ(value_of("2**3**2"), 512);
  EXPECT_EQ(value_of("(2^3)^2"), 64);
  EXPECT_EQ(value_of("-2^2"), -4);
  EXPECT_EQ(value_of("-x^2", {3, 0, 0}), -9);
  EXPECT_EQ(value_of("(-x)^2", {3, 0, 0}), 9);
  EXPECT_EQ(value_of("2^-1"), 0.5);
  EXPECT_EQ(value_of("x**2", {3, 0, 0}), 9);
  EXPECT_EQ(value_of("2*x^2", {3, 0, 0}), 18);
}

TEST(Expression, ParsesDecimalAndExponentNumbers) {
  EXPECT_EQ(value_of("1e-3"), 1e-3);
  EXPECT_EQ(value_of("2.5e+2"), 250);
  EXPECT_EQ(value_of("2.5E2"), 250);
  EXPECT_EQ(value_of(".5"), 0.5);
  EXPECT_EQ(value_of("3."), 3);
  EXPECT_EQ(value_of("0.125"), 0.125);
  EXPECT_DOUBLE_EQ(value_of("pi"), std::numbers::pi);
}

TEST(Expression, EvaluatesEveryFunction) {
  EXPECT_EQ(value_of("sqrt(16)"), 4);
  EXPECT_DOUBLE_EQ(value_of("cbrt(-27)"), -3);
  EXPECT_EQ(value_of("abs(-2.5)"), 2.5);
  EXPECT_EQ(value_of("exp(0)"), 1);
  EXPECT_EQ(value_of("log(1)"), 0);
  EXPECT_DOUBLE_EQ(value_of("sin(x)", {0.5, 0, 0}), std::sin(0.5));
  EXPECT_DOUBLE_EQ(value_of("cos(x)", {0.5, 0, 0}), std::cos(0.5));
  EXPECT_DOUBLE_EQ(value_of("tan(x)", {0.5, 0, 0}), std::tan(0.5));
  EXPECT_EQ(value_of("min(x, y)", {1, -2, 0}), -2);
  EXPECT_EQ(value_of("max(x, y)", {1, -2, 0}), 1);
  EXPECT_EQ(value_of("pow(x, 3)", {2, 0, 0}), 8);
  EXPECT_DOUBLE_EQ(value_of("pow(x, y)", {2, 0.5, 0}), std::sqrt(2.0));
  EXPECT_TRUE(std::isnan(value_of("log(x)", {-1, 0, 0})));
  EXPECT_TRUE(std::isnan(value_of("sqrt(x)", {-1, 0, 0})));
}

TEST(Expression, IntegerPowersOfNegativeBasesUseIntegerSemantics) {
  EXPECT_EQ(value_of("(-2)^3"), -8);
  EXPECT_EQ(value_of("x^3", {-2, 0, 0}), -8);
  EXPECT_EQ(value_of("x^4", {-2, 0, 0}), 16);
  EXPECT_EQ(value_of("x^(6/2)", {-2, 0, 0}), -8);
  EXPECT_EQ(value_of("x^-1", {-2, 0, 0}), -0.5);
  EXPECT_EQ(value_of("x^-2", {-2, 0, 0}), 0.25);
  EXPECT_EQ(value_of("pow(x, 5)", {-1, 0, 0}), -1);
  EXPECT_EQ(value_of("x^0", {-5, 0, 0}), 1);
  EXPECT_EQ(value_of("x^70", {-1, 0, 0}), 1);
  EXPECT_EQ(value_of("x^71", {-1, 0, 0}), -1);
}

TEST(Expression, RationalPowerWithOddDenominatorIsRealForNegativeBase) {
  EXPECT_NEAR(value_of("x^(2/3)", {-8, 0, 0}), 4, 1e-14);
  EXPECT_NEAR(value_of("x^(1/3)", {-8, 0, 0}), -2, 1e-14);
  EXPECT_NEAR(value_of("x^(5/3)", {-8, 0, 0}), -32, 1e-12);
  EXPECT_NEAR(value_of("x^(4/5)", {-32, 0, 0}), 16, 1e-12);
  EXPECT_NEAR(value_of("pow(x, 2/3)", {-8, 0, 0}), 4, 1e-14);
  EXPECT_NEAR(value_of("x^(-1/3)", {-8, 0, 0}), -0.5, 1e-15);
  EXPECT_NEAR(value_of("x^(-2/3)", {-8, 0, 0}), 0.25, 1e-15);
  // The exponent may be any constant subexpression close to p/q.
  EXPECT_NEAR(value_of("x^(4/6)", {-8, 0, 0}), 4, 1e-14);
  EXPECT_NEAR(value_of("x^0.6666666666667", {-8, 0, 0}), 4, 1e-11);
  EXPECT_NEAR(value_of("x^(1/3 + 1/3)", {-8, 0, 0}), 4, 1e-14);
  EXPECT_NEAR(value_of("(-8)^(1/3)"), -2, 1e-15);
  // Positive bases are unaffected.
  EXPECT_NEAR(value_of("x^(2/3)", {8, 0, 0}), 4, 1e-14);
}

TEST(Expression, OtherPowersOfNegativeBasesAreNaN) {
  EXPECT_TRUE(std::isnan(value_of("x^0.5", {-1, 0, 0})));
  EXPECT_TRUE(std::isnan(value_of("x^(1/2)", {-1, 0, 0})));
  EXPECT_TRUE(std::isnan(value_of("x^(3/4)", {-1, 0, 0})));
  EXPECT_TRUE(std::isnan(value_of("x^pi", {-1, 0, 0})));
  EXPECT_TRUE(std::isnan(value_of("pow(x, y)", {-1, 0.5, 0})));
  EXPECT_EQ(value_of("pow(x, y)", {-2, 3, 0}), -8);  // std::pow at an integral exponent
  // A tiny exponent is not mistaken for 0 (or 0/q).
  EXPECT_EQ(value_of("x^1e-13", {0, 0, 0}), 0);
  EXPECT_TRUE(std::isnan(value_of("x^1e-13", {-1, 0, 0})));
}

TEST(Expression, StarAndHeartEvaluateAtNegativeCoordinates) {
  auto star = make_expression_field("star");
  EXPECT_NEAR(eval_at(*star, {-0.125, 0.125, 0}).value, 0.5, 1e-15);
  EXPECT_NEAR(eval_at(*star, {-0.125, -0.125, 7}).value, 0.5, 1e-15);
  EXPECT_NEAR(eval_at(*star, {-1, -8, 0}).value, 5, 1e-14);
  auto heart = make_expression_field("heart");
  EXPECT_NEAR(eval_at(*heart, {-0.5, -0.5, 0}).value, -0.09375, 1e-15);
  EXPECT_NEAR(eval_at(*heart, {0.5, -1, 0}).value, 0.265625, 1e-15);
  EXPECT_NEAR(eval_at(*heart, {-1, 1, 0}).value, 0, 1e-15);
}

TEST(Expression, BuiltinsMatchHandComputedValues) {
  auto v = [](const char* name, Vec3 p) { return eval_at(*make_expression_field(name), p).value; };
  EXPECT_EQ(v("ellipsoid", {2, 0, 0}), 1);
  EXPECT_EQ(v("ellipsoid", {2, -2, 2}), 3);
  EXPECT_EQ(v("torus", {0.5, 0, 0}), 0);
  EXPECT_DOUBLE_EQ(v("torus", {0, 1, 0}), std::sqrt(12.0));
  EXPECT_EQ(v("bean", {1, 0, 0}), -2);
  EXPECT_EQ(v("klein", {0, 0, 0}), -1);
  EXPECT_EQ(v("conic", {3, 4, 1}), 4);
  EXPECT_EQ(v("quatrefoil", {1, 1, 0}), 7);
  EXPECT_EQ(v("mobius", {1, 1, 1}), -4);
  EXPECT_EQ(v("crosstorus", {0, 0, 0}), 1);
  EXPECT_EQ(v("stellated", {1, 0, 0}), 4);
  EXPECT_EQ(v("heart", {0, 1, 0}), 0);
}

TEST(Expression, BuiltinsMatchReferenceImplementationsAtRandomPoints) {
  auto pts = random_points(500, -1.2, 1.2, 11);
  for (const BuiltinFunction& b : builtin_functions()) {
    ExpressionField f(b.expression);
    for (Vec3 p : pts) {
      double ref = ref_builtin(b.name, p);
      EXPECT_NEAR(eval_at(f, p).value, ref, 1e-12 * (1 + std::fabs(ref))) << b.name;
    }
  }
}

TEST(Expression, BuiltinTableHasPaperFunctionsAndLooksUpCaseInsensitively) {
  std::vector<std::string> names;
  for (const BuiltinFunction& b : builtin_functions()) names.push_back(b.name);
  EXPECT_EQ(names, (std::vector<std::string>{"ellipsoid", "torus", "bean", "klein", "conic",
                                             "quatrefoil", "mobius", "crosstorus", "stellated",
                                             "star", "heart"}));
  ASSERT_NE(find_builtin("KLEIN"), nullptr);
  EXPECT_EQ(find_builtin("KLEIN")->name, "klein");
  EXPECT_FALSE(find_builtin("klein")->smooth);
  EXPECT_TRUE(find_builtin("torus")->smooth);
  EXPECT_EQ(find_builtin("nope"), nullptr);
  EXPECT_EQ(find_builtin("x"), nullptr);
}

TEST(Expression, MakeExpressionFieldPrefersBuiltinNamesElseParses) {
  auto torus = make_expression_field("Torus");
  EXPECT_EQ(torus->source(), find_builtin("torus")->expression);
  EXPECT_EQ(torus->name(), "torus");
  EXPECT_EQ(torus->description(), "torus: " + find_builtin("torus")->expression);
  auto expr = make_expression_field("x + 1");
  EXPECT_EQ(expr->source(), "x + 1");
  EXPECT_EQ(expr->description(), "expression: x + 1");
  EXPECT_EQ(eval_at(*expr, {2, 0, 0}).value, 3);
  EXPECT_THROW(make_expression_field("torus2"), InvalidInput);
}

// ---------------------------------------------------------------------------
// Gradients.

TEST(Expression, GradientOfEveryBuiltinMatchesCentralDifferences) {
  auto pts = random_points(200, -1, 1, 21);
  for (const BuiltinFunction& b : builtin_functions()) {
    ExpressionField f(b.expression);
    for (Vec3 p : pts) {
      if (b.name == "star" && (std::fabs(p.x) < 1e-2 || std::fabs(p.y) < 1e-2)) continue;
      if (b.name == "conic" && p.x * p.x + p.y * p.y < 1e-4) continue;
      expect_gradient_matches(f, p, b.name);
    }
  }
}

TEST(Expression, GradientOfEveryFunctionMatchesCentralDifferences) {
  auto pts = random_points(200, -1, 1, 31);
  for (const std::string& e : kFunctionExpressions) {
    ExpressionField f(e);
    for (Vec3 p : pts) {
      if (near_kink(e, p)) continue;
      if (!std::isfinite(eval_at(f, p).value)) continue;
      expect_gradient_matches(f, p, e);
    }
  }
}

TEST(Expression, RationalPowerGradientIsCorrectAtNegativeAndPositiveBases) {
  for (const char* e : {"x^(2/3)", "x^(1/3)", "x^(5/3)", "x^(4/5)", "x^(-1/3)", "x^(-2/3)",
                        "pow(x, 7/5)", "(x*y)^(2/3)"}) {
    ExpressionField f(e);
    for (double x : {-3.0, -0.7, -0.01, 0.02, 0.5, 2.0}) expect_gradient_matches(f, {x, 1.3, 0}, e);
  }
  // Closed form at x = -8: d/dx x^(2/3) = (2/3) * x^(-1/3) = -1/3.
  EXPECT_NEAR(eval_at(ExpressionField("x^(2/3)"), {-8, 0, 0}).gradient.x, -1.0 / 3, 1e-15);
  // d/dx x^(1/3) = (1/3) * |x|^(-2/3) = 1/12 on both sides.
  EXPECT_NEAR(eval_at(ExpressionField("x^(1/3)"), {-8, 0, 0}).gradient.x, 1.0 / 12, 1e-15);
  EXPECT_NEAR(eval_at(ExpressionField("x^(1/3)"), {8, 0, 0}).gradient.x, 1.0 / 12, 1e-15);
}

TEST(Expression, DerivativeConventionsAtSingularPoints) {
  // |x| and the symmetric cusp x^(2/3) have derivative 0 at 0.
  EXPECT_EQ(eval_at(ExpressionField("abs(x)"), {0, 0, 0}).gradient.x, 0);
  EXPECT_EQ(eval_at(ExpressionField("x^(2/3)"), {0, 0, 0}).gradient.x, 0);
  // Infinite slopes are +inf.
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(eval_at(ExpressionField("sqrt(x)"), {0, 0, 0}).gradient.x, inf);
  EXPECT_EQ(eval_at(ExpressionField("cbrt(x)"), {0, 0, 0}).gradient.x, inf);
  EXPECT_EQ(eval_at(ExpressionField("x^(1/3)"), {0, 0, 0}).gradient.x, inf);
  EXPECT_EQ(eval_at(ExpressionField("x^(5/3)"), {0, 0, 0}).gradient.x, 0);
  // ... but an infinite factor times a zero partial is 0: the conic's
  // gradient at its apex is finite.
  Sample apex = eval_at(*make_expression_field("conic"), {0, 0, 0});
  EXPECT_EQ(apex.value, 0);
  EXPECT_EQ(apex.gradient, (Vec3{0, 0, -1}));
  Sample sx = eval_at(ExpressionField("sqrt(x) + y"), {0, 0, 0});
  EXPECT_EQ(sx.gradient, (Vec3{inf, 1, 0}));
  // min/max take the active branch; ties take the first argument.
  EXPECT_EQ(eval_at(ExpressionField("min(x, 2*y)"), {1, 3, 0}).gradient, (Vec3{1, 0, 0}));
  EXPECT_EQ(eval_at(ExpressionField("min(x, 2*y)"), {1, 0.1, 0}).gradient, (Vec3{0, 2, 0}));
  EXPECT_EQ(eval_at(ExpressionField("max(x, 2*y)"), {1, 3, 0}).gradient, (Vec3{0, 2, 0}));
  EXPECT_EQ(eval_at(ExpressionField("min(x, 2*y)"), {1, 0.5, 0}).gradient, (Vec3{1, 0, 0}));
  // cbrt'(x) = 1 / (3 cbrt(x)^2).
  EXPECT_NEAR(eval_at(ExpressionField("cbrt(x)"), {-8, 0, 0}).gradient.x, 1.0 / 12, 1e-16);
}

TEST(Expression, NaNPropagatesThroughMinAndMax) {
  EXPECT_TRUE(std::isnan(value_of("min(x, log(y))", {1, -1, 0})));
  EXPECT_TRUE(std::isnan(value_of("min(log(y), x)", {1, -1, 0})));
  EXPECT_TRUE(std::isnan(value_of("max(x, sqrt(y))", {1, -1, 0})));
}

// ---------------------------------------------------------------------------
// Compilation.

TEST(Expression, ConstantFoldingDoesNotChangeResults) {
  auto pts = random_points(100, -2, 2, 41);
  ExpressionField folded("x*(2+3) + sin(0.5)*y - z/(1+1) + 2^3");
  EXPECT_EQ(folded.instruction_count(), 9u);  // x, *5, y, *c, +, z, /2, -, +8
  for (Vec3 p : pts) {
    double expect = p.x * 5 + std::sin(0.5) * p.y - p.z / 2 + 8;
    EXPECT_TRUE(same_bits(eval_at(folded, p).value, expect));
  }
  // A fully constant expression has no instructions and a zero gradient.
  ExpressionField constant("sqrt(16) + cos(0)*2^(1/3)");
  EXPECT_EQ(constant.instruction_count(), 0u);
  Sample s = eval_at(constant, {1, 2, 3});
  EXPECT_TRUE(same_bits(s.value, 4 + std::cos(0.0) * std::pow(2.0, 1.0 / 3)));
  EXPECT_EQ(s.gradient, (Vec3{0, 0, 0}));
  // Folding a rational power of a constant uses the same rule as evaluation.
  EXPECT_TRUE(same_bits(value_of("(-8)^(2/3)"), value_of("x^(2/3)", {-8, 0, 0})));
}

TEST(Expression, CommonSubexpressionsAreComputedOnce) {
  ExpressionField a("(x^2 + y^2 + z^2) * (x^2 + y^2 + z^2 - 1)");
  ExpressionField b("x^2 + y^2 + z^2");
  // b's 8 instructions, then "- 1" and "*".
  EXPECT_EQ(b.instruction_count(), 8u);
  EXPECT_EQ(a.instruction_count(), 10u);
  EXPECT_LE(make_expression_field("klein")->instruction_count(), 22u);
}

// ---------------------------------------------------------------------------
// Parse errors.

struct BadInput {
  std::string text;
  std::string message;  // expected substring of what()
};

TEST(Expression, ParseErrorsReportWhatWasExpectedAndZeroBasedPosition) {
  const std::vector<BadInput> cases = {
      {"", "expression: empty expression"},
      {"  \t ", "expression: empty expression"},
      {"sin(x+1", "expression: expected ')' at position 7"},
      {"(x+1", "expected ')' at position 4"},
      {"sine(x)", "expression: unknown function 'sine' at position 0"},
      {"x+ w", "expression: unknown variable 'w' at position 3"},
      {"min(x)", "expression: function 'min' takes 2 arguments at position 0"},
      {"2 + sqrt(x, y)", "function 'sqrt' takes 1 argument at position 4"},
      {"pow(x)", "function 'pow' takes 2 arguments at position 0"},
      {"max()", "function 'max' takes 2 arguments at position 0"},
      {"max(x,)", "at position 6"},
      {"min(x y)", "expected ',' or ')' at position 6"},
      {"x)", "unmatched ')' at position 1"},
      {"2x", "expected an operator or the end of the expression at position 1"},
      {"x +", "expected a number, variable, function or '(' at position 3"},
      {"x ^", "at position 3"},
      {"x # y", "at position 2"},
      {"1e", "expected digits of the exponent at position 2"},
      {"1e+", "at position 3"},
      {".", "malformed number at position 0"},
      {"1e999", "number out of range at position 0"},
      {"sin", "expected '(' after function 'sin' at position 3"},
      {"x * * y", "at position 4"},
      {"()", "at position 1"},
      {"X", "unknown variable 'X' at position 0"},
      {std::string("x\0y", 3), "at position 1"},
  };
  for (const BadInput& c : cases) {
    try {
      ExpressionField f(c.text);
      ADD_FAILURE() << "no error for '" << c.text << "'";
    } catch (const InvalidInput& e) {
      EXPECT_NE(std::string(e.what()).find(c.message), std::string::npos)
          << "input '" << c.text << "' gave: " << e.what();
    }
  }
}

TEST(Expression, NestingDepthAndLengthAreLimited) {
  auto nested = [](int depth) {
    return std::string(depth, '(') + "x" + std::string(depth, ')');
  };
  EXPECT_NO_THROW(ExpressionField(nested(200)));
  try {
    ExpressionField f(nested(1000));
    ADD_FAILURE();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("nesting deeper than 256"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ExpressionField(std::string(60000, '-') + "x"), InvalidInput);
  EXPECT_THROW(ExpressionField("sin(" + nested(300) + ")"), InvalidInput);
  std::string power = "x";
  for (int i = 0; i < 1000; ++i) power += "^x";
  EXPECT_THROW(ExpressionField{power}, InvalidInput);
  // Long flat sums are fine: they do not nest.
  std::string sum = "x";
  for (int i = 0; i < 20000; ++i) sum += "+y";
  ExpressionField flat(sum);
  EXPECT_EQ(eval_at(flat, {1, 1, 0}).value, 20001);
  try {
    ExpressionField f(std::string(kMaxExpressionLength + 1, ' '));
    ADD_FAILURE();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("longer than 65536"), std::string::npos) << e.what();
  }
}

TEST(Expression, ManyLiveSubexpressionsStillEvaluateCorrectly) {
  // Each (x+k) of the first sum is reused by the second, so all 600 stay
  // live at once: a wide register file with a shorter block.
  std::string first, second;
  for (int k = 1; k <= 600; ++k) {
    std::string t = "(x+" + std::to_string(k) + ")";
    first += (k == 1 ? "" : "+") + t;
    second += "+" + t + "*0.5";
  }
  ExpressionField f(first + second);
  auto pts = random_points(300, 0, 1, 5);
  std::vector<double> v(pts.size());
  std::vector<Vec3> grad(pts.size());
  f.evaluate(pts, {}, v, grad);
  for (size_t i = 0; i < pts.size(); ++i) {
    double expect = 1.5 * (600 * pts[i].x + 600 * 601 / 2);
    EXPECT_NEAR(v[i], expect, 1e-9 * expect);
    EXPECT_NEAR(grad[i].x, 900, 1e-9);
    EXPECT_TRUE(same_bits(v[i], eval_at(f, pts[i]).value));
  }
}

// ---------------------------------------------------------------------------
// Batches and threads.

std::vector<std::string> all_test_expressions() {
  std::vector<std::string> all = kFunctionExpressions;
  for (const BuiltinFunction& b : builtin_functions()) all.push_back(b.expression);
  all.push_back("3.5");
  all.push_back("y");
  return all;
}

TEST(Expression, BatchEvaluationEqualsSinglePointEvaluationBitForBit) {
  auto pts = random_points(1000, -1.5, 1.5, 51);
  pts[3] = {0, 0, 0};
  pts[500] = {-0.0, 0, -0.0};
  for (const std::string& e : all_test_expressions()) {
    ExpressionField f(e);
    std::vector<double> v(pts.size());
    std::vector<Vec3> g(pts.size());
    f.evaluate(pts, {}, v, g);
    // And in uneven chunks.
    std::vector<double> v2(pts.size());
    std::vector<Vec3> g2(pts.size());
    for (size_t start = 0; start < pts.size(); start += 77) {
      size_t n = std::min<size_t>(77, pts.size() - start);
      f.evaluate(std::span(pts).subspan(start, n), {}, std::span(v2).subspan(start, n),
                 std::span(g2).subspan(start, n));
    }
    for (size_t i = 0; i < pts.size(); ++i) {
      Sample s = eval_at(f, pts[i]);
      ASSERT_TRUE(same_bits(v[i], s.value)) << e << " at " << i;
      ASSERT_TRUE(same_bits(g[i].x, s.gradient.x) && same_bits(g[i].y, s.gradient.y) &&
                  same_bits(g[i].z, s.gradient.z))
          << e << " at " << i;
      ASSERT_TRUE(same_bits(v2[i], s.value)) << e << " at " << i;
      ASSERT_TRUE(same_bits(g2[i].x, s.gradient.x)) << e << " at " << i;
    }
  }
}

TEST(Expression, FacesAreOptionalAndSizesAreChecked) {
  ExpressionField f("x + y");
  std::vector<Vec3> pts = {{1, 2, 3}, {4, 5, 6}};
  std::vector<uint32_t> faces = {7, kNoFace};
  std::vector<double> v(2);
  std::vector<Vec3> g(2);
  f.evaluate(pts, faces, v, g);
  EXPECT_EQ(v, (std::vector<double>{3, 9}));
  f.evaluate(pts, {}, v, g);
  EXPECT_EQ(v, (std::vector<double>{3, 9}));
  EXPECT_EQ(g[1], (Vec3{1, 1, 0}));
  f.evaluate({}, {}, {}, {});  // no points at all
  std::vector<double> short_v(1);
  EXPECT_THROW(f.evaluate(pts, {}, short_v, g), InvalidInput);
  std::vector<uint32_t> short_faces(1);
  EXPECT_THROW(f.evaluate(pts, short_faces, v, g), InvalidInput);
}

TEST(Expression, ConcurrentEvaluationFromTwoThreadsGivesIdenticalResults) {
  auto f = make_expression_field("klein");
  ExpressionField g("sin(x)*exp(y) + x^(2/3) + min(x, z)");
  auto pts = random_points(20000, -1, 1, 61);
  auto run = [&](const Field& field, std::vector<double>& v, std::vector<Vec3>& grad) {
    v.assign(pts.size(), 0);
    grad.assign(pts.size(), Vec3{});
    for (int rep = 0; rep < 5; ++rep) field.evaluate(pts, {}, v, grad);
  };
  std::vector<double> ref_f, ref_g, v1, v2, v3, v4;
  std::vector<Vec3> gref_f, gref_g, g1, g2, g3, g4;
  run(*f, ref_f, gref_f);
  run(g, ref_g, gref_g);
  std::optional<Interval> r1, r2;
  std::thread t1([&] {
    run(*f, v1, g1);
    run(g, v3, g3);
    r1 = g.range(Box3{{-1, -1, -1}, {1, 1, 1}});
  });
  std::thread t2([&] {
    run(g, v4, g4);
    run(*f, v2, g2);
    r2 = g.range(Box3{{-1, -1, -1}, {1, 1, 1}});
  });
  t1.join();
  t2.join();
  for (size_t i = 0; i < pts.size(); ++i) {
    ASSERT_TRUE(same_bits(v1[i], ref_f[i]) && same_bits(v2[i], ref_f[i]));
    ASSERT_TRUE(same_bits(v3[i], ref_g[i]) && same_bits(v4[i], ref_g[i]));
    ASSERT_TRUE(g1[i] == gref_f[i] && g2[i] == gref_f[i]);
    ASSERT_TRUE(g3[i] == gref_g[i] && g4[i] == gref_g[i]);
  }
  ASSERT_TRUE(r1 && r2);
  EXPECT_EQ(r1->lo, r2->lo);
  EXPECT_EQ(r1->hi, r2->hi);
}

TEST(Expression, MovedFieldKeepsWorking) {
  ExpressionField a("x*2");
  ExpressionField b(std::move(a));
  EXPECT_EQ(eval_at(b, {3, 0, 0}).value, 6);
  ExpressionField c("y");
  c = std::move(b);
  EXPECT_EQ(eval_at(c, {3, 0, 0}).value, 6);
  EXPECT_EQ(c.source(), "x*2");
}

// ---------------------------------------------------------------------------
// Interval bounds.

// Samples random boxes and points in them; every finite value must lie in
// the range. Returns how many boxes gave a bound.
int check_range_conservative(const ExpressionField& f, unsigned seed, double spread) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> center(-spread, spread);
  std::uniform_real_distribution<double> log_half(std::log(1e-4), std::log(2.0));
  std::uniform_real_distribution<double> unit(0, 1);
  int bounded = 0;
  for (int box_i = 0; box_i < 150; ++box_i) {
    Vec3 c{center(rng), center(rng), center(rng)};
    Vec3 h{std::exp(log_half(rng)), std::exp(log_half(rng)), std::exp(log_half(rng))};
    if (box_i % 10 == 0) h = {0, h.y, 0};  // degenerate boxes too
    Box3 box{c - h, c + h};
    std::optional<Interval> r = f.range(box);
    if (!r) continue;
    ++bounded;
    EXPECT_LE(r->lo, r->hi);
    std::vector<Vec3> pts;
    for (int k = 0; k < 8; ++k)  // corners
      pts.push_back({k & 1 ? box.hi.x : box.lo.x, k & 2 ? box.hi.y : box.lo.y,
                     k & 4 ? box.hi.z : box.lo.z});
    for (int k = 0; k < 200; ++k)
      pts.push_back({box.lo.x + unit(rng) * (box.hi.x - box.lo.x),
                     box.lo.y + unit(rng) * (box.hi.y - box.lo.y),
                     box.lo.z + unit(rng) * (box.hi.z - box.lo.z)});
    std::vector<double> v(pts.size());
    std::vector<Vec3> g(pts.size());
    f.evaluate(pts, {}, v, g);
    for (size_t i = 0; i < pts.size(); ++i) {
      if (!std::isfinite(v[i])) continue;
      if (!r->contains(v[i])) {
        ADD_FAILURE() << f.source() << ": f(" << pts[i].x << "," << pts[i].y << "," << pts[i].z
                      << ") = " << v[i] << " outside [" << r->lo << ", " << r->hi << "]";
        return bounded;
      }
    }
  }
  return bounded;
}

TEST(Expression, RangeIsConservativeForEveryBuiltinOnRandomBoxes) {
  unsigned seed = 71;
  for (const BuiltinFunction& b : builtin_functions()) {
    ExpressionField f(b.expression);
    // Polynomials and these roots are bounded on every bounded box.
    EXPECT_EQ(check_range_conservative(f, seed++, 1.5), 150) << b.name;
  }
}

TEST(Expression, RangeIsConservativeForEveryFunctionOnRandomBoxes) {
  std::vector<std::string> exprs = kFunctionExpressions;
  for (const char* e : {"sqrt(x)", "log(x)", "log(x*y)", "x^(-2/3)", "x^(-1/3)", "x^(3/5)",
                        "x^(-2)", "x^(-3)", "x^7 - y^6", "1/x", "x/y", "tan(3*x)", "sin(5*x*y)",
                        "cos(4*z - x)", "exp(3*x) - exp(-3*y)", "pow(x, y)", "x^0.5",
                        "x^-0.5", "abs(x - y) - abs(z)", "min(x*y, z) + max(x, -y)",
                        "sin(1/x)", "cbrt(x - y)", "sqrt(x^2 + y^2) - z", "-x^(2/3)",
                        // huge integral exponents keep integer semantics
                        "x^(3^20)", "(x - y)^(2^60)", "(x+-z^-2)^66^60"}) {
    exprs.push_back(e);
  }
  unsigned seed = 91;
  for (const std::string& e : exprs) {
    ExpressionField f(e);
    check_range_conservative(f, seed++, 2.0);
    check_range_conservative(f, seed++, 20.0);
  }
}

TEST(Expression, RangeHandlesDomainsPolesAndParity) {
  auto range = [](const char* e, double lo, double hi) {
    return ExpressionField(e).range(Box3{{lo, lo, lo}, {hi, hi, hi}});
  };
  auto r = range("x^2", -1, 2);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->lo, 0, 1e-300);
  EXPECT_LE(r->lo, 0);
  EXPECT_NEAR(r->hi, 4, 1e-13);
  r = range("x^3", -1, 2);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->lo, -1, 1e-13);
  EXPECT_NEAR(r->hi, 8, 1e-13);
  r = range("x^(2/3)", -8, 1);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->lo, 0, 1e-300);
  EXPECT_NEAR(r->hi, 4, 1e-12);
  r = range("x^(1/3)", -8, 1);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->lo, -2, 1e-12);
  EXPECT_NEAR(r->hi, 1, 1e-12);
  r = range("sqrt(x)", -1, 4);  // NaN part ignored
  ASSERT_TRUE(r);
  EXPECT_LE(r->lo, 0);
  EXPECT_NEAR(r->hi, 2, 1e-13);
  r = range("sin(x)", 0, std::numbers::pi);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->hi, 1, 1e-13);
  EXPECT_NEAR(r->lo, 0, 1e-13);
  r = range("cos(x)", 0.1, 3);
  ASSERT_TRUE(r);
  EXPECT_NEAR(r->hi, std::cos(0.1), 1e-13);
  EXPECT_NEAR(r->lo, std::cos(3.0), 1e-13);
  r = range("sin(1/x)", -1, 1);  // unbounded inner, bounded outer
  ASSERT_TRUE(r);
  EXPECT_EQ(r->lo, -1);
  EXPECT_EQ(r->hi, 1);
  EXPECT_FALSE(range("tan(x)", 1, 2));      // pole at pi/2
  EXPECT_TRUE(range("tan(x)", -1, 1));
  EXPECT_FALSE(range("log(x)", -1, 1));     // unbounded below
  EXPECT_FALSE(range("sqrt(x)", -2, -1));   // nowhere real
  EXPECT_FALSE(range("1/x", -1, 1));
  EXPECT_FALSE(range("x^(-2/3)", -1, 1));
  EXPECT_TRUE(range("1/x", 1, 2));
  r = range("7", -1, 1);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->lo, 7);
  EXPECT_EQ(r->hi, 7);
  EXPECT_FALSE(ExpressionField("x").range(Box3{{1, 0, 0}, {0, 1, 1}}));  // inverted box
  EXPECT_FALSE(ExpressionField("log(0)").range(Box3{{0, 0, 0}, {1, 1, 1}}));
}

// ---------------------------------------------------------------------------
// Micro-benchmark: run with --gtest_also_run_disabled_tests.

TEST(Expression, DISABLED_MicroBenchmarkValueAndGradient) {
  const size_t n = 1 << 20;
  auto pts = random_points(n, -1, 1, 99);
  std::vector<double> v(n);
  std::vector<Vec3> g(n);
  for (const BuiltinFunction& b : builtin_functions()) {
    ExpressionField f(b.expression);
    double best = 1e300;
    for (int rep = 0; rep < 5; ++rep) {
      // Thread CPU time: the build machine is shared and often loaded.
      timespec t0{}, t1{};
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t0);
      f.evaluate(pts, {}, v, g);
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t1);
      double ns = (t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec);
      best = std::min(best, ns / n);
    }
    std::printf("%-12s %3zu instructions  %6.2f ns/point\n", b.name.c_str(), f.instruction_count(),
                best);
  }
}

}  // namespace
}  // namespace isoslice
