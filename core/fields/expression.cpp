// The expression language: a recursive-descent parser that builds a
// constant-folded, hash-consed DAG, compiled into register bytecode. Each
// register holds a block of points in SoA form: value and the three partials
// (forward-mode differentiation). Evaluation runs instruction-outer,
// lane-inner so the simple ops vectorize.
#include "core/fields/expression.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <numbers>
#include <tuple>
#include <vector>

#include "core/errors.h"

namespace isoslice {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------
// Operations. Nodes of the DAG and instructions share this set.

enum class Op : uint8_t {
  kConst,   // c
  kVarX,    // x
  kVarY,    // y
  kVarZ,    // z
  kNeg,     // -a
  kAdd,     // a + b
  kSub,     // a - b
  kMul,     // a * b
  kDiv,     // a / b
  kAddC,    // a + c
  kMulC,    // a * c
  kSubCR,   // c - a
  kDivC,    // a / c
  kDivCR,   // c / a
  kSq,      // a * a
  kPowI,    // a ^ p, integer p
  kPowRat,  // a ^ (p/q), odd q > 1, real for negative a; c = p/q
  kPowReal, // a ^ c, constant non-rational c (NaN for negative a)
  kPow,     // a ^ b, both variable
  kSqrt,
  kCbrt,
  kAbs,
  kExp,
  kLog,
  kSin,
  kCos,
  kTan,
  kMin,
  kMax,
};

struct Node {
  Op op = Op::kConst;
  int32_t a = -1, b = -1;  // child node indices, -1 if unused
  int32_t p = 0, q = 1;    // exponent numerator / denominator for kPowI, kPowRat
  double c = 0;            // constant operand
};

// ---------------------------------------------------------------------------
// Scalar kernels shared by constant folding, batch evaluation and interval
// bounds, so a folded constant is bit-identical to the evaluated one.

// x^n by repeated squaring (integer semantics for negative x). Large |n| goes
// through std::pow, which has the same semantics for integral exponents.
inline double pow_int(double x, int32_t n) {
  if (n > 64 || n < -64) return std::pow(x, static_cast<double>(n));
  unsigned m = static_cast<unsigned>(n < 0 ? -n : n);
  double result = 1.0, base = x;
  bool first = true;
  while (m != 0) {
    if (m & 1u) {
      result = first ? base : result * base;
      first = false;
    }
    m >>= 1u;
    if (m != 0) base *= base;
  }
  return n < 0 ? 1.0 / result : result;
}

// sign(x)^p * |x|^e with e = p/q; real-valued for negative x. (std::pow
// beats cbrt-based special cases for q = 3 in glibc.)
inline double pow_rational(double x, int32_t p, double e) {
  double r = std::pow(std::fabs(x), e);
  return ((p & 1) != 0 && x < 0) ? -r : r;
}

// NaN-propagating min/max; on ties the first argument wins.
inline bool pick_second_min(double a, double b) { return b < a || b != b; }
inline bool pick_second_max(double a, double b) { return b > a || b != b; }
inline double min_value(double a, double b) { return pick_second_min(a, b) ? b : a; }
inline double max_value(double a, double b) { return pick_second_max(a, b) ? b : a; }

double apply_unary(Op op, double a) {
  switch (op) {
    case Op::kNeg: return -a;
    case Op::kSqrt: return std::sqrt(a);
    case Op::kCbrt: return std::cbrt(a);
    case Op::kAbs: return std::fabs(a);
    case Op::kExp: return std::exp(a);
    case Op::kLog: return std::log(a);
    case Op::kSin: return std::sin(a);
    case Op::kCos: return std::cos(a);
    case Op::kTan: return std::tan(a);
    case Op::kSq: return a * a;
    default: return kNaN;
  }
}

// Classification of a constant exponent.
struct Exponent {
  enum Kind { kInteger, kRational, kReal } kind = kReal;
  int32_t p = 0, q = 1;
};

Exponent classify_exponent(double e) {
  Exponent r;
  if (!std::isfinite(e)) return r;
  const double tol = 1e-12 * std::max(1.0, std::fabs(e));
  if (std::fabs(e) <= 1e9) {
    double n = std::round(e);
    // Exponent 0 only when exact: x^1e-13 is not the constant 1.
    if (std::fabs(e - n) <= tol && (n != 0 || e == 0)) {
      r.kind = Exponent::kInteger;
      r.p = static_cast<int32_t>(n);
      return r;
    }
  }
  if (std::fabs(e) <= 1e6) {
    // The smallest odd denominator wins, so p/q comes out in lowest terms.
    for (int32_t q = 3; q <= 99; q += 2) {
      double p = std::round(e * q);
      if (p != 0 && std::fabs(p / q - e) <= tol) {
        r.kind = Exponent::kRational;
        r.p = static_cast<int32_t>(p);
        r.q = q;
        return r;
      }
    }
  }
  return r;
}

// a ^ e for a constant exponent, as the compiled program computes it.
double pow_constant(double a, double e) {
  Exponent k = classify_exponent(e);
  switch (k.kind) {
    case Exponent::kInteger: return pow_int(a, k.p);
    case Exponent::kRational:
      return pow_rational(a, k.p, static_cast<double>(k.p) / k.q);
    case Exponent::kReal: break;
  }
  return std::pow(a, e);
}

// ---------------------------------------------------------------------------
// DAG builder: constant folding, algebraic identities that are exact in IEEE
// arithmetic, and merging of identical subexpressions.

class Builder {
 public:
  const std::vector<Node>& nodes() const { return nodes_; }

  int constant(double c) {
    Node n;
    n.op = Op::kConst;
    n.c = c;
    return add(n);
  }
  int variable(int axis) {
    Node n;
    n.op = axis == 0 ? Op::kVarX : axis == 1 ? Op::kVarY : Op::kVarZ;
    return add(n);
  }

  int unary(Op op, int a) {
    if (is_const(a)) return constant(apply_unary(op, nodes_[a].c));
    if (op == Op::kNeg && nodes_[a].op == Op::kNeg) return nodes_[a].a;
    return node(op, a);
  }

  int add_op(int a, int b) {
    if (is_const(a) && is_const(b)) return constant(cval(a) + cval(b));
    if (is_const(a)) std::swap(a, b);  // addition commutes exactly
    if (is_const(b)) return cval(b) == 0 ? a : node(Op::kAddC, a, -1, cval(b));
    return node(Op::kAdd, a, b);
  }
  int sub_op(int a, int b) {
    if (is_const(a) && is_const(b)) return constant(cval(a) - cval(b));
    // a - c == a + (-c) exactly in IEEE arithmetic.
    if (is_const(b)) return cval(b) == 0 ? a : node(Op::kAddC, a, -1, -cval(b));
    if (is_const(a)) return node(Op::kSubCR, b, -1, cval(a));
    return node(Op::kSub, a, b);
  }
  int mul_op(int a, int b) {
    if (is_const(a) && is_const(b)) return constant(cval(a) * cval(b));
    if (is_const(a)) std::swap(a, b);
    if (is_const(b)) {
      double c = cval(b);
      if (c == 1) return a;
      if (c == -1) return unary(Op::kNeg, a);
      return node(Op::kMulC, a, -1, c);
    }
    if (a == b) return node(Op::kSq, a);
    return node(Op::kMul, a, b);
  }
  int div_op(int a, int b) {
    if (is_const(a) && is_const(b)) return constant(cval(a) / cval(b));
    if (is_const(b)) return cval(b) == 1 ? a : node(Op::kDivC, a, -1, cval(b));
    if (is_const(a)) return node(Op::kDivCR, b, -1, cval(a));
    return node(Op::kDiv, a, b);
  }
  int min_max(Op op, int a, int b) {
    if (is_const(a) && is_const(b))
      return constant(op == Op::kMin ? min_value(cval(a), cval(b)) : max_value(cval(a), cval(b)));
    if (a == b) return a;
    return node(op, a, b);
  }
  int pow_op(int a, int b) {
    if (!is_const(b)) return node(Op::kPow, a, b);
    double e = cval(b);
    if (is_const(a)) return constant(pow_constant(cval(a), e));
    Exponent k = classify_exponent(e);
    if (k.kind == Exponent::kInteger) {
      if (k.p == 0) return constant(1.0);  // as std::pow: x^0 = 1 for every x
      if (k.p == 1) return a;
      if (k.p == 2) return node(Op::kSq, a);
      Node n;
      n.op = Op::kPowI;
      n.a = a;
      n.p = k.p;
      return add(n);
    }
    Node n;
    n.a = a;
    if (k.kind == Exponent::kRational) {
      n.op = Op::kPowRat;
      n.p = k.p;
      n.q = k.q;
      n.c = static_cast<double>(k.p) / k.q;
    } else {
      n.op = Op::kPowReal;
      n.c = e;
    }
    return add(n);
  }

  bool is_const(int i) const { return nodes_[i].op == Op::kConst; }
  double cval(int i) const { return nodes_[i].c; }

 private:
  int node(Op op, int a, int b = -1, double c = 0) {
    Node n;
    n.op = op;
    n.a = a;
    n.b = b;
    n.c = c;
    return add(n);
  }
  int add(const Node& n) {
    auto key = std::make_tuple(static_cast<int>(n.op), n.a, n.b, n.p, n.q,
                               std::bit_cast<uint64_t>(n.c));
    auto [it, inserted] = index_.try_emplace(key, static_cast<int>(nodes_.size()));
    if (inserted) nodes_.push_back(n);
    return it->second;
  }

  std::vector<Node> nodes_;
  std::map<std::tuple<int, int32_t, int32_t, int32_t, int32_t, uint64_t>, int> index_;
};

// ---------------------------------------------------------------------------
// Parser.

struct FunctionInfo {
  const char* name;
  int arity;
  Op op;
};

constexpr FunctionInfo kFunctions[] = {
    {"sqrt", 1, Op::kSqrt}, {"cbrt", 1, Op::kCbrt}, {"abs", 1, Op::kAbs},
    {"exp", 1, Op::kExp},   {"log", 1, Op::kLog},   {"sin", 1, Op::kSin},
    {"cos", 1, Op::kCos},   {"tan", 1, Op::kTan},   {"min", 2, Op::kMin},
    {"max", 2, Op::kMax},   {"pow", 2, Op::kPow},
};

const FunctionInfo* find_function(std::string_view name) {
  for (const FunctionInfo& f : kFunctions)
    if (name == f.name) return &f;
  return nullptr;
}

// Quotes untrusted text for an error message: printable ASCII as is, other
// bytes as \xNN, long names cut short.
std::string quoted(std::string_view text) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out = "'";
  size_t n = std::min<size_t>(text.size(), 40);
  for (size_t i = 0; i < n; ++i) {
    unsigned char ch = static_cast<unsigned char>(text[i]);
    if (ch >= 0x20 && ch < 0x7f) {
      out += static_cast<char>(ch);
    } else {
      out += "\\x";
      out += kHex[ch >> 4];
      out += kHex[ch & 15];
    }
  }
  if (text.size() > n) out += "...";
  out += "'";
  return out;
}

bool is_space(char ch) {
  return ch == ' ' || ch == '\t' || ch == '\n' || ch == '\r' || ch == '\f' || ch == '\v';
}
bool is_digit(char ch) { return ch >= '0' && ch <= '9'; }
bool is_ident_start(char ch) {
  return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || ch == '_';
}
bool is_ident_char(char ch) { return is_ident_start(ch) || is_digit(ch); }

class Parser {
 public:
  Parser(std::string_view text, Builder& builder) : text_(text), b_(builder) {}

  int parse() {
    if (text_.size() > kMaxExpressionLength)
      throw InvalidInput("expression: longer than " + std::to_string(kMaxExpressionLength) +
                         " characters");
    skip_space();
    if (pos_ == text_.size()) throw InvalidInput("expression: empty expression");
    int root = parse_sum();
    skip_space();
    if (pos_ != text_.size()) {
      if (text_[pos_] == ')') fail("unmatched ')'");
      fail("expected an operator or the end of the expression");
    }
    return root;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { fail_at(what, pos_); }
  [[noreturn]] void fail_at(const std::string& what, size_t pos) const {
    throw InvalidInput("expression: " + what + " at position " + std::to_string(pos));
  }

  void skip_space() {
    while (pos_ < text_.size() && is_space(text_[pos_])) ++pos_;
  }
  char peek() const { return pos_ < text_.size() ? text_[pos_] : '\0'; }
  bool at_end() const { return pos_ >= text_.size(); }
  bool at_power() const {
    return peek() == '^' || (peek() == '*' && pos_ + 1 < text_.size() && text_[pos_ + 1] == '*');
  }

  // sum := product (('+' | '-') product)*
  int parse_sum() {
    int left = parse_product();
    for (;;) {
      skip_space();
      char ch = peek();
      if (at_end() || (ch != '+' && ch != '-')) return left;
      ++pos_;
      int right = parse_product();
      left = ch == '+' ? b_.add_op(left, right) : b_.sub_op(left, right);
    }
  }

  // product := unary (('*' | '/') unary)*
  int parse_product() {
    int left = parse_unary();
    for (;;) {
      skip_space();
      char ch = peek();
      if (at_end() || (ch != '*' && ch != '/') || at_power()) return left;
      ++pos_;
      int right = parse_unary();
      left = ch == '*' ? b_.mul_op(left, right) : b_.div_op(left, right);
    }
  }

  // unary := ('-' | '+') unary | power. Every recursive cycle of the grammar
  // passes here, so this is where nesting depth is bounded.
  int parse_unary() {
    skip_space();
    if (++depth_ > kMaxExpressionDepth)
      fail("nesting deeper than " + std::to_string(kMaxExpressionDepth) + " levels");
    int result;
    char ch = peek();
    if (!at_end() && (ch == '-' || ch == '+')) {
      ++pos_;
      int operand = parse_unary();
      result = ch == '-' ? b_.unary(Op::kNeg, operand) : operand;
    } else {
      result = parse_power();
    }
    --depth_;
    return result;
  }

  // power := primary (('^' | '**') unary)?   (right-associative)
  int parse_power() {
    int base = parse_primary();
    skip_space();
    if (!at_power()) return base;
    pos_ += peek() == '^' ? 1 : 2;
    int exponent = parse_unary();
    return b_.pow_op(base, exponent);
  }

  int parse_primary() {
    skip_space();
    if (at_end()) fail("expected a number, variable, function or '('");
    char ch = peek();
    if (is_digit(ch) || ch == '.') return parse_number();
    if (is_ident_start(ch)) return parse_identifier();
    if (ch == '(') {
      ++pos_;
      int inner = parse_sum();
      expect(')');
      return inner;
    }
    fail("expected a number, variable, function or '(' but found " + quoted(text_.substr(pos_, 1)));
  }

  void expect(char ch) {
    skip_space();
    if (peek() != ch || at_end()) fail(std::string("expected '") + ch + "'");
    ++pos_;
  }

  int parse_number() {
    size_t start = pos_;
    size_t digits = 0;
    while (is_digit(peek()) && !at_end()) ++pos_, ++digits;
    if (peek() == '.' && !at_end()) {
      ++pos_;
      while (is_digit(peek()) && !at_end()) ++pos_, ++digits;
    }
    if (digits == 0) fail_at("malformed number", start);
    if ((peek() == 'e' || peek() == 'E') && !at_end()) {
      ++pos_;
      if ((peek() == '+' || peek() == '-') && !at_end()) ++pos_;
      if (!is_digit(peek()) || at_end()) fail("expected digits of the exponent");
      while (is_digit(peek()) && !at_end()) ++pos_;
    }
    double value = 0;
    const char* first = text_.data() + start;
    const char* last = text_.data() + pos_;
    auto [ptr, ec] = std::from_chars(first, last, value);
    if (ec == std::errc::result_out_of_range) fail_at("number out of range", start);
    if (ec != std::errc() || ptr != last) fail_at("malformed number", start);
    return b_.constant(value);
  }

  int parse_identifier() {
    size_t start = pos_;
    while (!at_end() && is_ident_char(peek())) ++pos_;
    std::string_view name = text_.substr(start, pos_ - start);
    skip_space();
    if (!at_end() && peek() == '(') {
      const FunctionInfo* f = find_function(name);
      if (f == nullptr) fail_at("unknown function " + quoted(name), start);
      ++pos_;
      std::vector<int> args;
      skip_space();
      if (peek() != ')' || at_end()) {
        args.push_back(parse_sum());
        for (;;) {
          skip_space();
          if (!at_end() && peek() == ',') {
            ++pos_;
            args.push_back(parse_sum());
          } else {
            break;
          }
        }
      }
      skip_space();
      if (at_end() || peek() != ')')
        fail(f->arity == 1 || args.empty() ? "expected ')'" : "expected ',' or ')'");
      ++pos_;
      if (static_cast<int>(args.size()) != f->arity)
        fail_at("function '" + std::string(f->name) + "' takes " + std::to_string(f->arity) +
                    (f->arity == 1 ? " argument" : " arguments"),
                start);
      switch (f->op) {
        case Op::kMin:
        case Op::kMax: return b_.min_max(f->op, args[0], args[1]);
        case Op::kPow: return b_.pow_op(args[0], args[1]);
        default: return b_.unary(f->op, args[0]);
      }
    }
    if (name == "x") return b_.variable(0);
    if (name == "y") return b_.variable(1);
    if (name == "z") return b_.variable(2);
    if (name == "pi") return b_.constant(std::numbers::pi);
    if (find_function(name) != nullptr)
      fail_at("expected '(' after function " + quoted(name), pos_);
    fail_at("unknown variable " + quoted(name), start);
  }

  std::string_view text_;
  Builder& b_;
  size_t pos_ = 0;
  int depth_ = 0;
};

// ---------------------------------------------------------------------------
// Compiled program.

struct Instr {
  Op op;
  int32_t dst, a = -1, b = -1;
  int32_t p = 0;
  double c = 0;
  double c0 = 0;  // derivative factor at a == 0 (kPowRat, kPowReal)
};

// Scratch rows per register: value, d/dx, d/dy, d/dz.
constexpr int kRows = 4;

// ---------------------------------------------------------------------------
// Interval arithmetic. Intervals may have infinite bounds; `empty` means the
// subexpression is NaN (nowhere real) on the whole box.

struct Range {
  double lo = -kInf, hi = kInf;
  bool empty = false;
};

Range make_range(double lo, double hi) { return Range{lo, hi, false}; }
Range entire() { return Range{}; }
Range empty_range() { return Range{kNaN, kNaN, true}; }

// Rounds the bounds outward by a relative `rel` and one more ulp, which
// covers the rounding of the operation itself and of libm (a few ulps).
// Overflowed bounds stand for huge finite values, so +inf as a lower bound
// becomes the largest double.
// std::nextafter(v, -inf) and (v, +inf), inline: the loop search calls
// widen for every operation of every box, and the libm call dominated it.
// Same results, including at zero (the smallest subnormal) and at +-inf.
inline double next_down(double v) {
  if (v == 0) return -std::numeric_limits<double>::denorm_min();
  if (!std::isfinite(v)) return v == kInf ? std::numeric_limits<double>::max() : v;
  const uint64_t bits = std::bit_cast<uint64_t>(v);
  return std::bit_cast<double>(v > 0 ? bits - 1 : bits + 1);
}
inline double next_up(double v) {
  if (v == 0) return std::numeric_limits<double>::denorm_min();
  if (!std::isfinite(v)) return v == -kInf ? -std::numeric_limits<double>::max() : v;
  const uint64_t bits = std::bit_cast<uint64_t>(v);
  return std::bit_cast<double>(v > 0 ? bits + 1 : bits - 1);
}

Range widen(Range r, double rel = 1e-15) {
  if (r.empty) return r;
  auto down = [rel](double v) {
    if (std::isnan(v)) return -kInf;
    if (std::isinf(v)) return v > 0 ? std::numeric_limits<double>::max() : v;
    return next_down(v - std::fabs(v) * rel);
  };
  auto up = [rel](double v) {
    if (std::isnan(v)) return kInf;
    if (std::isinf(v)) return v < 0 ? -std::numeric_limits<double>::max() : v;
    return next_up(v + std::fabs(v) * rel);
  };
  return make_range(down(r.lo), up(r.hi));
}

// Product of bounds where 0 * inf is 0: infinite bounds stand for unbounded
// finite values, and zero times any finite value is zero.
double bound_mul(double a, double b) { return (a == 0 || b == 0) ? 0.0 : a * b; }

Range range_mul(Range a, Range b) {
  if (a.empty || b.empty) return empty_range();
  double p[4] = {bound_mul(a.lo, b.lo), bound_mul(a.lo, b.hi), bound_mul(a.hi, b.lo),
                 bound_mul(a.hi, b.hi)};
  return widen(make_range(*std::min_element(p, p + 4), *std::max_element(p, p + 4)));
}

Range range_div(Range a, Range b) {
  if (a.empty || b.empty) return empty_range();
  if (b.lo == 0 && b.hi == 0) return empty_range();  // only +-inf or NaN
  if (b.lo <= 0 && b.hi >= 0) return entire();
  double p[4] = {a.lo / b.lo, a.lo / b.hi, a.hi / b.lo, a.hi / b.hi};
  for (double v : p)
    if (std::isnan(v)) return entire();
  return widen(make_range(*std::min_element(p, p + 4), *std::max_element(p, p + 4)));
}

Range range_sq(Range a) {
  if (a.empty) return a;
  double l = a.lo * a.lo, h = a.hi * a.hi;
  if (a.lo <= 0 && a.hi >= 0) return widen(make_range(0, std::max(l, h)));
  return widen(make_range(std::min(l, h), std::max(l, h)));
}

// |a| as an interval of non-negative values.
Range range_abs(Range a) {
  if (a.empty) return a;
  if (a.lo >= 0) return a;
  if (a.hi <= 0) return make_range(-a.hi, -a.lo);
  return make_range(0, std::max(-a.lo, a.hi));
}

Range range_pow_int(Range a, int32_t n) {
  if (a.empty) return a;
  // Repeated squaring is monotone in |a|; the widening covers its rounding.
  double rel = 1e-15 + 4.5e-16 * std::min(std::abs(static_cast<double>(n)), 200.0);
  if (n > 0) {
    if (n % 2 == 0) {
      Range m = range_abs(a);
      return widen(make_range(pow_int(m.lo, n), pow_int(m.hi, n)), rel);
    }
    return widen(make_range(pow_int(a.lo, n), pow_int(a.hi, n)), rel);
  }
  // Negative powers: pole at 0.
  if (a.lo <= 0 && a.hi >= 0) {
    if (a.lo == 0 && a.hi == 0) return empty_range();
    if (n % 2 == 0) {
      Range m = range_abs(a);
      return widen(make_range(pow_int(m.hi, n), kInf), rel);
    }
    return entire();
  }
  double l = pow_int(a.lo, n), h = pow_int(a.hi, n);
  return widen(make_range(std::min(l, h), std::max(l, h)), rel);
}

// Relative widening for std::pow with a rounded exponent: the exponent's own
// rounding moves t^e by about |e ln t| * 2^-53.
double pow_rel(double e, double t0, double t1) {
  double l = 0;
  for (double t : {t0, t1})
    if (t > 0 && std::isfinite(t)) l = std::max(l, std::fabs(std::log(t)));
  return 1e-15 + 2.3e-16 * std::fabs(e) * l;
}

Range range_pow_rational(Range a, int32_t p, double e) {
  if (a.empty) return a;
  Range m = range_abs(a);
  double rel = pow_rel(e, m.lo, m.hi);
  double g_lo = std::pow(m.lo, e), g_hi = std::pow(m.hi, e);
  Range g = e > 0 ? make_range(g_lo, g_hi) : make_range(g_hi, g_lo);
  if (p % 2 == 0) return widen(g, rel);
  if (a.lo >= 0) return widen(g, rel);
  if (a.hi <= 0) return widen(make_range(-g.hi, -g.lo), rel);
  if (e > 0) return widen(make_range(pow_rational(a.lo, p, e), pow_rational(a.hi, p, e)), rel);
  return entire();
}

Range range_pow_real(Range a, double e) {
  if (a.empty) return a;
  // An infinite exponent (folded from an overflowing constant) makes
  // std::pow jump between 0, 1, inf and NaN: no useful bound.
  if (!std::isfinite(e)) return entire();
  // Integral exponents too large for kPowI (|e| > 1e9): std::pow gives them
  // integer semantics for negative bases, with the parity of e.
  if (std::floor(e) == e) {
    bool odd = std::fabs(e) < 9007199254740992.0 && std::fmod(e, 2.0) != 0;
    return range_pow_rational(a, odd ? 1 : 0, e);
  }
  if (a.hi < 0) return empty_range();
  double lo = std::max(a.lo, 0.0);
  double rel = pow_rel(e, lo, a.hi);
  double l = std::pow(lo, e), h = std::pow(a.hi, e);
  return widen(make_range(std::min(l, h), std::max(l, h)), rel);
}

Range range_exp(Range a) {
  if (a.empty) return a;
  return widen(make_range(std::exp(a.lo), std::exp(a.hi)));
}

Range range_log(Range a) {
  if (a.empty) return a;
  if (a.hi < 0) return empty_range();
  return widen(make_range(std::log(std::max(a.lo, 0.0)), std::log(a.hi)));
}

// Whether [lo, hi] contains some point `offset + k * period`. Inaccuracy in
// the reduction only errs towards "yes" thanks to the margin.
bool contains_periodic(double lo, double hi, double offset, double period) {
  double margin = 1e-9 * (1 + std::max(std::fabs(lo), std::fabs(hi)));
  double k = std::ceil((lo - margin - offset) / period);
  return offset + k * period <= hi + margin;
}

// Beyond this magnitude the reduction above is too inexact to trust.
constexpr double kTrigLimit = 1e6;

Range range_sin_cos(Range a, bool is_cos) {
  if (a.empty) return a;
  if (!std::isfinite(a.lo) || !std::isfinite(a.hi)) return make_range(-1, 1);
  auto f = [is_cos](double v) { return is_cos ? std::cos(v) : std::sin(v); };
  if (a.lo == a.hi) return widen(make_range(f(a.lo), f(a.lo)));
  constexpr double two_pi = 2 * std::numbers::pi;
  if (a.hi - a.lo >= two_pi || std::fabs(a.lo) > kTrigLimit || std::fabs(a.hi) > kTrigLimit)
    return make_range(-1, 1);
  double fl = f(a.lo), fh = f(a.hi);
  double lo = std::min(fl, fh), hi = std::max(fl, fh);
  double max_at = is_cos ? 0.0 : std::numbers::pi / 2;
  double min_at = is_cos ? std::numbers::pi : -std::numbers::pi / 2;
  if (contains_periodic(a.lo, a.hi, max_at, two_pi)) hi = 1;
  if (contains_periodic(a.lo, a.hi, min_at, two_pi)) lo = -1;
  Range r = widen(make_range(lo, hi));
  return make_range(std::max(r.lo, -1.0), std::min(r.hi, 1.0));
}

Range range_tan(Range a) {
  if (a.empty) return a;
  if (!std::isfinite(a.lo) || !std::isfinite(a.hi)) return entire();
  if (a.lo == a.hi) return widen(make_range(std::tan(a.lo), std::tan(a.lo)));
  if (a.hi - a.lo >= std::numbers::pi || std::fabs(a.lo) > kTrigLimit ||
      std::fabs(a.hi) > kTrigLimit)
    return entire();
  if (contains_periodic(a.lo, a.hi, std::numbers::pi / 2, std::numbers::pi)) return entire();
  return widen(make_range(std::tan(a.lo), std::tan(a.hi)));
}

Range range_min_max(Range a, Range b, bool is_min) {
  if (a.empty || b.empty) return empty_range();
  if (is_min) return make_range(std::min(a.lo, b.lo), std::min(a.hi, b.hi));
  return make_range(std::max(a.lo, b.lo), std::max(a.hi, b.hi));
}

Range range_general_pow(Range a, Range b) {
  // pow(NaN, 0) and pow(1, NaN) are 1, and negative bases give real values
  // at integral exponents: only the positive-base case is bounded here.
  if (a.empty || b.empty || a.lo <= 0) return entire();
  Range la = widen(make_range(std::log(a.lo), std::log(a.hi)));
  return widen(range_exp(range_mul(b, la)));
}

// ---------------------------------------------------------------------------
// Batch kernels. Register r of the scratch block is rows [4r, 4r+4) of length
// `stride`; kernels touch lanes [0, n).

using Row = double*;
using CRow = const double*;

// The chain rule with the convention inf * 0 = 0: a zero inner partial means
// the subexpression does not depend on that variable here.
// The product is computed unconditionally so the select vectorizes.
inline double chain(double outer, double inner) {
  double product = outer * inner;
  return inner == 0 ? 0.0 : product;
}

template <class F>
inline void unary_rows(int n, int stride, CRow __restrict a, Row __restrict o, F value_and_slope) {
  // Pass 1 stores values and outer derivatives (in o's value row and a
  // temporary in o's last partial row); pass 2 applies the chain rule.
  Row __restrict ov = o;
  Row __restrict slope = o + 3 * stride;
  for (int i = 0; i < n; ++i) value_and_slope(a[i], ov[i], slope[i]);
  for (int k = 1; k <= 2; ++k) {
    CRow __restrict ak = a + k * stride;
    Row __restrict ok = o + k * stride;
    for (int i = 0; i < n; ++i) ok[i] = chain(slope[i], ak[i]);
  }
  CRow __restrict a3 = a + 3 * stride;
  for (int i = 0; i < n; ++i) slope[i] = chain(slope[i], a3[i]);
}

// Unary op whose outer derivative is always finite: plain products.
template <class F>
inline void smooth_unary_rows(int n, int stride, CRow __restrict a, Row __restrict o,
                              F value_and_slope) {
  Row __restrict ov = o;
  Row __restrict slope = o + 3 * stride;
  for (int i = 0; i < n; ++i) value_and_slope(a[i], ov[i], slope[i]);
  for (int k = 1; k <= 2; ++k) {
    CRow __restrict ak = a + k * stride;
    Row __restrict ok = o + k * stride;
    for (int i = 0; i < n; ++i) ok[i] = slope[i] * ak[i];
  }
  CRow __restrict a3 = a + 3 * stride;
  for (int i = 0; i < n; ++i) slope[i] = slope[i] * a3[i];
}

void run_add(int n, int s, CRow __restrict a, CRow __restrict b, Row __restrict o) {
  for (int k = 0; k < kRows; ++k)
    for (int i = 0; i < n; ++i) o[k * s + i] = a[k * s + i] + b[k * s + i];
}

void run_sub(int n, int s, CRow __restrict a, CRow __restrict b, Row __restrict o) {
  for (int k = 0; k < kRows; ++k)
    for (int i = 0; i < n; ++i) o[k * s + i] = a[k * s + i] - b[k * s + i];
}

void run_mul(int n, int s, CRow __restrict a, CRow __restrict b, Row __restrict o) {
  for (int i = 0; i < n; ++i) o[i] = a[i] * b[i];
  for (int k = 1; k < kRows; ++k)
    for (int i = 0; i < n; ++i) o[k * s + i] = a[k * s + i] * b[i] + a[i] * b[k * s + i];
}

void run_div(int n, int s, CRow __restrict a, CRow __restrict b, Row __restrict o) {
  for (int i = 0; i < n; ++i) o[i] = a[i] / b[i];
  for (int k = 1; k < kRows; ++k)
    for (int i = 0; i < n; ++i) o[k * s + i] = (a[k * s + i] - o[i] * b[k * s + i]) / b[i];
}

void run_min_max(int n, int s, CRow __restrict a, CRow __restrict b, Row __restrict o,
                 bool is_min) {
  for (int i = 0; i < n; ++i) {
    bool second = is_min ? pick_second_min(a[i], b[i]) : pick_second_max(a[i], b[i]);
    for (int k = 0; k < kRows; ++k) o[k * s + i] = second ? b[k * s + i] : a[k * s + i];
  }
}

void run_add_c(int n, int s, CRow __restrict a, Row __restrict o, double c) {
  for (int i = 0; i < n; ++i) o[i] = a[i] + c;
  for (int k = 1; k < kRows; ++k)
    for (int i = 0; i < n; ++i) o[k * s + i] = a[k * s + i];
}

void run_mul_c(int n, int s, CRow __restrict a, Row __restrict o, double c) {
  for (int k = 0; k < kRows; ++k)
    for (int i = 0; i < n; ++i) o[k * s + i] = a[k * s + i] * c;
}

void run_neg(int n, int s, CRow __restrict a, Row __restrict o) {
  for (int k = 0; k < kRows; ++k)
    for (int i = 0; i < n; ++i) o[k * s + i] = -a[k * s + i];
}

void run_sub_cr(int n, int s, CRow __restrict a, Row __restrict o, double c) {
  for (int i = 0; i < n; ++i) o[i] = c - a[i];
  for (int k = 1; k < kRows; ++k)
    for (int i = 0; i < n; ++i) o[k * s + i] = -a[k * s + i];
}

void run_div_c(int n, int s, CRow __restrict a, Row __restrict o, double c) {
  for (int k = 0; k < kRows; ++k)
    for (int i = 0; i < n; ++i) o[k * s + i] = a[k * s + i] / c;
}

void run_sq(int n, int s, CRow __restrict a, Row __restrict o) {
  for (int i = 0; i < n; ++i) o[i] = a[i] * a[i];
  for (int k = 1; k < kRows; ++k)
    for (int i = 0; i < n; ++i) o[k * s + i] = (2 * a[i]) * a[k * s + i];
}

template <int32_t N>
void run_pow_fixed(int n, int s, CRow __restrict a, Row __restrict o) {
  smooth_unary_rows(n, s, a, o, [](double v, double& out, double& slope) {
    out = pow_int(v, N);
    slope = N * pow_int(v, N - 1);
  });
}

void run_pow_int(int n, int s, CRow __restrict a, Row __restrict o, int32_t p) {
  switch (p) {
    case 3: return run_pow_fixed<3>(n, s, a, o);
    case 4: return run_pow_fixed<4>(n, s, a, o);
    case 5: return run_pow_fixed<5>(n, s, a, o);
    case 6: return run_pow_fixed<6>(n, s, a, o);
    default: break;
  }
  unary_rows(n, s, a, o, [p](double v, double& out, double& slope) {
    out = pow_int(v, p);
    // p * v^(p-1); p - 1 cannot overflow because |p| <= 1e9.
    slope = p * pow_int(v, p - 1);
  });
}

}  // namespace

// ---------------------------------------------------------------------------

namespace {

struct CompiledProgram {
  std::string source;
  std::string name;
  std::vector<Instr> code;
  int registers = 0;
  int result = -1;      // result register, or -1 if the expression is constant
  double constant = 0;  // value when result == -1
  int block = 64;       // lanes per block
};

// Block length: 64 lanes, fewer for programs with very many live registers
// so the per-thread scratch stays around a megabyte.
int choose_block(int registers) {
  if (registers <= 256) return 64;
  int b = (64 * 256 / registers) / 8 * 8;
  return std::max(b, 8);
}

void compile(const Builder& builder, int root, CompiledProgram& prog) {
  const std::vector<Node>& nodes = builder.nodes();
  if (nodes[root].op == Op::kConst) {
    prog.result = -1;
    prog.constant = nodes[root].c;
    return;
  }
  // Children always precede parents, so one backward sweep marks what the
  // root needs and one forward sweep finds each node's last use.
  const int count = root + 1;
  std::vector<char> live(count, 0);
  live[root] = 1;
  for (int i = root; i >= 0; --i) {
    if (!live[i]) continue;
    if (nodes[i].a >= 0) live[nodes[i].a] = 1;
    if (nodes[i].b >= 0) live[nodes[i].b] = 1;
  }
  std::vector<int> last_use(count, -1);
  for (int i = 0; i < count; ++i) {
    if (!live[i]) continue;
    if (nodes[i].a >= 0) last_use[nodes[i].a] = i;
    if (nodes[i].b >= 0) last_use[nodes[i].b] = i;
  }
  std::vector<int> reg(count, -1);
  std::vector<int> free_regs;
  int registers = 0;
  for (int i = 0; i < count; ++i) {
    if (!live[i]) continue;
    const Node& n = nodes[i];
    Instr ins;
    ins.op = n.op;
    ins.a = n.a >= 0 ? reg[n.a] : -1;
    ins.b = n.b >= 0 ? reg[n.b] : -1;
    ins.p = n.p;
    ins.c = n.c;
    if (n.op == Op::kPowRat) {
      double e = n.c;
      ins.c0 = e > 1 ? 0.0 : e < 0 ? kNaN : (n.p & 1) ? kInf : 0.0;
    } else if (n.op == Op::kPowReal) {
      ins.c0 = n.c * std::pow(0.0, n.c - 1);
    }
    // The destination never aliases an operand (kernels use __restrict).
    if (free_regs.empty()) {
      ins.dst = registers++;
    } else {
      ins.dst = free_regs.back();
      free_regs.pop_back();
    }
    reg[i] = ins.dst;
    prog.code.push_back(ins);
    if (n.a >= 0 && last_use[n.a] == i) free_regs.push_back(reg[n.a]);
    if (n.b >= 0 && n.b != n.a && last_use[n.b] == i) free_regs.push_back(reg[n.b]);
  }
  prog.registers = registers;
  prog.result = reg[root];
  prog.block = choose_block(registers);
}

// Runs the program on lanes [0, n) of one block whose points are given.
void run_block(const CompiledProgram& prog, const Vec3* points, int n, double* scratch) {
  const int s = prog.block;
  auto row = [&](int r) { return scratch + static_cast<size_t>(r) * kRows * s; };
  for (const Instr& ins : prog.code) {
    double* o = row(ins.dst);
    const double* a = ins.a >= 0 ? row(ins.a) : nullptr;
    const double* b = ins.b >= 0 ? row(ins.b) : nullptr;
    switch (ins.op) {
      case Op::kConst:
        for (int i = 0; i < n; ++i) o[i] = ins.c;
        for (int k = 1; k < kRows; ++k) std::fill(o + k * s, o + k * s + n, 0.0);
        break;
      case Op::kVarX:
      case Op::kVarY:
      case Op::kVarZ: {
        int axis = static_cast<int>(ins.op) - static_cast<int>(Op::kVarX);
        if (axis == 0)
          for (int i = 0; i < n; ++i) o[i] = points[i].x;
        else if (axis == 1)
          for (int i = 0; i < n; ++i) o[i] = points[i].y;
        else
          for (int i = 0; i < n; ++i) o[i] = points[i].z;
        for (int k = 1; k < kRows; ++k) std::fill(o + k * s, o + k * s + n, k == axis + 1 ? 1.0 : 0.0);
        break;
      }
      case Op::kNeg: run_neg(n, s, a, o); break;
      case Op::kAdd: run_add(n, s, a, b, o); break;
      case Op::kSub: run_sub(n, s, a, b, o); break;
      case Op::kMul: run_mul(n, s, a, b, o); break;
      case Op::kDiv: run_div(n, s, a, b, o); break;
      case Op::kAddC: run_add_c(n, s, a, o, ins.c); break;
      case Op::kMulC: run_mul_c(n, s, a, o, ins.c); break;
      case Op::kSubCR: run_sub_cr(n, s, a, o, ins.c); break;
      case Op::kDivC: run_div_c(n, s, a, o, ins.c); break;
      case Op::kDivCR: {
        const double c = ins.c;
        smooth_unary_rows(n, s, a, o, [c](double v, double& out, double& slope) {
          out = c / v;
          slope = -out / v;
        });
        break;
      }
      case Op::kSq: run_sq(n, s, a, o); break;
      case Op::kPowI: run_pow_int(n, s, a, o, ins.p); break;
      case Op::kPowRat: {
        const int32_t p = ins.p;
        const double e = ins.c, at_zero = ins.c0;
        // d/dx sign(x)^p |x|^e = e * sign(x)^(p+1) |x|^(e-1) = e * f(x) / x.
        unary_rows(n, s, a, o, [p, e, at_zero](double v, double& out, double& slope) {
          out = pow_rational(v, p, e);
          slope = v != 0 ? e * out / v : at_zero;
        });
        break;
      }
      case Op::kPowReal: {
        const double e = ins.c, at_zero = ins.c0;
        unary_rows(n, s, a, o, [e, at_zero](double v, double& out, double& slope) {
          out = std::pow(v, e);
          slope = v != 0 ? e * out / v : at_zero;
        });
        break;
      }
      case Op::kPow:
        for (int i = 0; i < n; ++i) {
          double av = a[i], bv = b[i];
          double v = std::pow(av, bv);
          o[i] = v;
          double slope_a = bv * std::pow(av, bv - 1);
          double slope_b = v * std::log(av);
          for (int k = 1; k < kRows; ++k)
            o[k * s + i] = chain(slope_a, a[k * s + i]) + chain(slope_b, b[k * s + i]);
        }
        break;
      case Op::kSqrt:
        unary_rows(n, s, a, o, [](double v, double& out, double& slope) {
          out = std::sqrt(v);
          slope = 0.5 / out;
        });
        break;
      case Op::kCbrt:
        unary_rows(n, s, a, o, [](double v, double& out, double& slope) {
          out = std::cbrt(v);
          slope = 1.0 / (3.0 * out * out);
        });
        break;
      case Op::kAbs:
        smooth_unary_rows(n, s, a, o, [](double v, double& out, double& slope) {
          out = std::fabs(v);
          slope = static_cast<double>((v > 0) - (v < 0));
        });
        break;
      case Op::kExp:
        smooth_unary_rows(n, s, a, o, [](double v, double& out, double& slope) {
          out = std::exp(v);
          slope = out;
        });
        break;
      case Op::kLog:
        unary_rows(n, s, a, o, [](double v, double& out, double& slope) {
          out = std::log(v);
          slope = 1.0 / v;
        });
        break;
      case Op::kSin:
        smooth_unary_rows(n, s, a, o, [](double v, double& out, double& slope) {
          out = std::sin(v);
          slope = std::cos(v);
        });
        break;
      case Op::kCos:
        smooth_unary_rows(n, s, a, o, [](double v, double& out, double& slope) {
          out = std::cos(v);
          slope = -std::sin(v);
        });
        break;
      case Op::kTan:
        smooth_unary_rows(n, s, a, o, [](double v, double& out, double& slope) {
          out = std::tan(v);
          slope = 1.0 + out * out;
        });
        break;
      case Op::kMin: run_min_max(n, s, a, b, o, true); break;
      case Op::kMax: run_min_max(n, s, a, b, o, false); break;
    }
  }
}

}  // namespace

struct ExpressionField::Program : CompiledProgram {};

ExpressionField::ExpressionField(std::string_view source)
    : ExpressionField(source, std::string_view()) {}

ExpressionField::ExpressionField(std::string_view source, std::string_view name)
    : program_(std::make_unique<Program>()) {
  Builder builder;
  Parser parser(source, builder);
  int root = parser.parse();
  program_->source = std::string(source);
  program_->name = std::string(name);
  compile(builder, root, *program_);
}

ExpressionField::~ExpressionField() = default;
ExpressionField::ExpressionField(ExpressionField&&) noexcept = default;
ExpressionField& ExpressionField::operator=(ExpressionField&&) noexcept = default;

void ExpressionField::evaluate(std::span<const Vec3> points, std::span<const uint32_t> faces,
                               std::span<double> values, std::span<Vec3> gradients) const {
  if (values.size() != points.size() || gradients.size() != points.size() ||
      (!faces.empty() && faces.size() != points.size()))
    throw InvalidInput("expression: evaluate got " + std::to_string(points.size()) + " points, " +
                       std::to_string(faces.size()) + " faces, " +
                       std::to_string(values.size()) + " values and " +
                       std::to_string(gradients.size()) + " gradients");
  const Program& prog = *program_;
  const size_t total = points.size();
  if (prog.result < 0) {
    std::fill(values.begin(), values.end(), prog.constant);
    std::fill(gradients.begin(), gradients.end(), Vec3{});
    return;
  }
  // Per-thread scratch: evaluate may run concurrently on several threads.
  thread_local std::vector<double> scratch;
  const size_t need = static_cast<size_t>(prog.registers) * kRows * prog.block;
  if (scratch.size() < need) scratch.resize(need);
  const int block = prog.block;
  const double* out = scratch.data() + static_cast<size_t>(prog.result) * kRows * block;
  for (size_t start = 0; start < total; start += block) {
    const int n = static_cast<int>(std::min<size_t>(block, total - start));
    run_block(prog, points.data() + start, n, scratch.data());
    for (int i = 0; i < n; ++i) {
      values[start + i] = out[i];
      gradients[start + i] = Vec3{out[block + i], out[2 * block + i], out[3 * block + i]};
    }
  }
}

std::optional<Interval> ExpressionField::range(const Box3& box) const {
  const Program& prog = *program_;
  auto finish = [](Range r) -> std::optional<Interval> {
    if (r.empty || !std::isfinite(r.lo) || !std::isfinite(r.hi)) return std::nullopt;
    return Interval{r.lo, r.hi};
  };
  if (prog.result < 0) return finish(make_range(prog.constant, prog.constant));
  const double lo[3] = {box.lo.x, box.lo.y, box.lo.z};
  const double hi[3] = {box.hi.x, box.hi.y, box.hi.z};
  for (int k = 0; k < 3; ++k)
    if (!(lo[k] <= hi[k])) return std::nullopt;  // inverted or NaN box

  thread_local std::vector<Range> regs;
  if (regs.size() < static_cast<size_t>(prog.registers)) regs.resize(prog.registers);
  for (const Instr& ins : prog.code) {
    Range a = ins.a >= 0 ? regs[ins.a] : Range{};
    Range b = ins.b >= 0 ? regs[ins.b] : Range{};
    const Range c = make_range(ins.c, ins.c);
    Range r;
    switch (ins.op) {
      case Op::kConst: r = std::isnan(ins.c) ? empty_range() : c; break;
      case Op::kVarX:
      case Op::kVarY:
      case Op::kVarZ: {
        int axis = static_cast<int>(ins.op) - static_cast<int>(Op::kVarX);
        r = make_range(lo[axis], hi[axis]);
        break;
      }
      case Op::kNeg: r = a.empty ? a : make_range(-a.hi, -a.lo); break;
      case Op::kAdd:
      case Op::kAddC:
        if (ins.op == Op::kAddC) b = c;
        r = (a.empty || b.empty) ? empty_range() : widen(make_range(a.lo + b.lo, a.hi + b.hi));
        break;
      case Op::kSub:
      case Op::kSubCR:
        if (ins.op == Op::kSubCR) std::swap(a, b), a = c;
        r = (a.empty || b.empty) ? empty_range() : widen(make_range(a.lo - b.hi, a.hi - b.lo));
        break;
      case Op::kMul: r = range_mul(a, b); break;
      case Op::kMulC: r = range_mul(a, c); break;
      case Op::kDiv: r = range_div(a, b); break;
      case Op::kDivC: r = range_div(a, c); break;
      case Op::kDivCR: r = range_div(c, a); break;
      case Op::kSq: r = range_sq(a); break;
      case Op::kPowI: r = range_pow_int(a, ins.p); break;
      case Op::kPowRat: r = range_pow_rational(a, ins.p, ins.c); break;
      case Op::kPowReal: r = range_pow_real(a, ins.c); break;
      case Op::kPow: r = range_general_pow(a, b); break;
      case Op::kSqrt:
        if (a.empty || a.hi < 0) {
          r = empty_range();
        } else {
          r = widen(make_range(std::sqrt(std::max(a.lo, 0.0)), std::sqrt(a.hi)));
        }
        break;
      case Op::kCbrt: r = a.empty ? a : widen(make_range(std::cbrt(a.lo), std::cbrt(a.hi))); break;
      case Op::kAbs: r = range_abs(a); break;
      case Op::kExp: r = range_exp(a); break;
      case Op::kLog: r = range_log(a); break;
      case Op::kSin: r = range_sin_cos(a, false); break;
      case Op::kCos: r = range_sin_cos(a, true); break;
      case Op::kTan: r = range_tan(a); break;
      case Op::kMin: r = range_min_max(a, b, true); break;
      case Op::kMax: r = range_min_max(a, b, false); break;
    }
    regs[ins.dst] = r;
  }
  return finish(regs[prog.result]);
}

std::string ExpressionField::description() const {
  return (program_->name.empty() ? std::string("expression") : program_->name) + ": " +
         program_->source;
}

const std::string& ExpressionField::source() const { return program_->source; }

const std::string& ExpressionField::name() const { return program_->name; }

size_t ExpressionField::instruction_count() const { return program_->code.size(); }

}  // namespace isoslice
