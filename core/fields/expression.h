// Field descriptions: a small expression language over x, y, z, compiled
// once into a form that evaluates value and exact gradient over batches.
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include "core/field.h"

namespace isoslice {

/// A field given by an expression such as "sqrt(x^2+y^2) - z".
/// Grammar: numbers, x y z, + - * / ^, unary minus, parentheses, and the
/// functions sqrt cbrt abs exp log sin cos tan min max pow.
/// x^(p/q) with a constant rational exponent of odd q is real-valued for
/// negative x (sign(x)^p * |x|^(p/q)); cbrt always is.
class ExpressionField : public Field {
 public:
  /// Parses and compiles. Throws InvalidInput with what was expected and the
  /// character position, e.g. "expression: expected ')' at position 7".
  explicit ExpressionField(std::string_view source);
  ~ExpressionField() override;
  ExpressionField(ExpressionField&&) noexcept;
  ExpressionField& operator=(ExpressionField&&) noexcept;

  void evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                std::span<double> values, std::span<Vec3> gradients) const override;
  std::optional<Interval> range(const Box3& box) const override;
  std::string description() const override;

  const std::string& source() const;

 private:
  struct Program;
  std::unique_ptr<Program> program_;
};

}  // namespace isoslice
