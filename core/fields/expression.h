// Field descriptions: a small expression language over x, y, z, compiled
// once into a form that evaluates value and exact gradient over batches.
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <string_view>

#include "core/field.h"

namespace isoslice {

/// Longest accepted source text, in bytes (the parser takes untrusted input).
inline constexpr size_t kMaxExpressionLength = 64 * 1024;
/// Deepest accepted nesting of parentheses, unary signs, powers and calls.
inline constexpr int kMaxExpressionDepth = 256;

/// A field given by an expression such as "sqrt(x^2+y^2) - z".
/// Grammar: numbers, x y z, + - * / ^, unary minus, parentheses, and the
/// functions sqrt cbrt abs exp log sin cos tan min max pow.
/// x^(p/q) with a constant rational exponent of odd q is real-valued for
/// negative x (sign(x)^p * |x|^(p/q)); cbrt always is.
///
/// More precisely: ^ and its synonym ** are right-associative and bind tighter
/// than unary minus (-x^2 = -(x^2), 2^3^2 = 512); `pi` is a constant. Integer
/// exponents use integer semantics ((-2)^3 = -8). A constant exponent within
/// 1e-12 of p/q with odd q <= 99 is treated as that rational. Any other
/// power of a negative base is NaN.
///
/// Gradients are exact (forward-mode differentiation). Where a derivative is
/// infinite (sqrt, cbrt, log or x^(p/q), p/q < 1, at 0) it is +-inf, and an
/// infinite factor times a zero inner partial gives 0, so sqrt(x^2+y^2) - z
/// has gradient (0, 0, -1) at the origin. At symmetric cusps (abs, even-p
/// rational powers such as x^(2/3)) the derivative at 0 is 0. min/max take
/// the gradient of the active argument (the first one on ties).
class ExpressionField : public Field {
 public:
  /// Parses and compiles. Throws InvalidInput with what was expected and the
  /// character position, e.g. "expression: expected ')' at position 7".
  /// Positions are 0-based byte offsets into `source`.
  explicit ExpressionField(std::string_view source);
  /// As above; description() then names the field, e.g. "torus: sqrt(...)".
  ExpressionField(std::string_view source, std::string_view name);
  ~ExpressionField() override;
  ExpressionField(ExpressionField&&) noexcept;
  ExpressionField& operator=(ExpressionField&&) noexcept;

  /// Value and gradient at each point; `faces` is ignored (may be empty).
  /// Throws InvalidInput if the span sizes disagree. Thread-safe.
  void evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                std::span<double> values, std::span<Vec3> gradients) const override;
  /// Natural interval extension over the box, widened outward by a few ulps.
  /// Contains every real value f takes in the box; points where f is NaN are
  /// ignored. nullopt if the bound is unbounded, or f is nowhere real there.
  std::optional<Interval> range(const Box3& box) const override;
  /// "expression: <source>", or "<name>: <source>" if named.
  std::string description() const override;

  /// The source text as given.
  const std::string& source() const;
  /// The name given at construction, or empty.
  const std::string& name() const;
  /// Number of compiled instructions (after constant folding and merging of
  /// common subexpressions); for tests and diagnostics.
  size_t instruction_count() const;

 private:
  struct Program;
  std::unique_ptr<Program> program_;
};

}  // namespace isoslice
