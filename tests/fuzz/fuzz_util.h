// Helpers shared by the libFuzzer targets of tests/fuzz: reporting a broken
// invariant, reading structured values off the front of the input, and a
// per-process scratch directory for readers that take a path.
#pragma once

#include <bit>
#include <cmath>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>
#include <unistd.h>

namespace isoslice::fuzz {

/// Reports a broken invariant and aborts, which libFuzzer records as a crash
/// (the input goes to the artifact directory).
[[noreturn]] inline void fail(const char* target, const char* fmt, ...) {
  std::fprintf(stderr, "%s: invariant violated: ", target);
  va_list ap;
  va_start(ap, fmt);
  std::vfprintf(stderr, fmt, ap);
  va_end(ap);
  std::fputc('\n', stderr);
  std::abort();
}

inline bool same_bits(double a, double b) {
  return std::bit_cast<uint64_t>(a) == std::bit_cast<uint64_t>(b);
}

// Element-wise equality, floating-point elements bit for bit.
template <class T>
bool same_array(const std::vector<T>& a, const std::vector<T>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i)
    if constexpr (std::is_floating_point_v<T>) {
      if (!same_bits(a[i], b[i])) return false;
    } else if (a[i] != b[i]) {
      return false;
    }
  return true;
}

/// Reads fixed-size values from the front of the input; past its end every
/// read gives zero, so any prefix of a valid input decodes to something.
class Bytes {
 public:
  Bytes(const uint8_t* data, size_t size) : p_(data), end_(data + size) {}
  bool empty() const { return p_ == end_; }
  size_t left() const { return static_cast<size_t>(end_ - p_); }
  uint8_t u8() { return p_ < end_ ? *p_++ : 0; }
  uint16_t u16() {
    uint16_t lo = u8();
    return static_cast<uint16_t>(lo | (uint16_t{u8()} << 8));
  }
  /// A number over a wide range of magnitudes in three bytes: a decimal
  /// exponent in [-30, 30] and a signed 16-bit mantissa in units of 1/8192,
  /// so the bytes 00 00 20 (exponent 0, mantissa 0x2000 = 8192) are 1.0 and the
  /// magnitudes reach about 4e30 (past the 1e30 coordinate cap).
  double number() {
    const int8_t e = static_cast<int8_t>(u8());
    const int16_t m = static_cast<int16_t>(u16());
    const int exponent = e < -30 ? -30 : e > 30 ? 30 : e;
    return (m / 8192.0) * std::pow(10.0, exponent);
  }
  /// The rest of the input.
  std::string_view rest() {
    std::string_view s(reinterpret_cast<const char*>(p_), left());
    p_ = end_;
    return s;
  }
  /// The next n bytes (fewer at the end).
  std::string_view take(size_t n) {
    if (n > left()) n = left();
    std::string_view s(reinterpret_cast<const char*>(p_), n);
    p_ += n;
    return s;
  }

 private:
  const uint8_t* p_;
  const uint8_t* end_;
};

/// A scratch directory of this process, created on first use and removed at
/// exit.
inline const std::filesystem::path& scratch_dir() {
  static const std::filesystem::path dir = [] {
    std::string tmpl = (std::filesystem::temp_directory_path() / "isoslice-fuzz-XXXXXX").string();
    if (!mkdtemp(tmpl.data())) {
      std::perror("mkdtemp");
      std::abort();
    }
    static std::string keep = tmpl;
    std::atexit([] {
      std::error_code ec;
      std::filesystem::remove_all(keep, ec);
    });
    return std::filesystem::path(tmpl);
  }();
  return dir;
}

/// Writes `bytes` to `name` in the scratch directory and returns its path.
inline std::string write_scratch(const std::string& name, std::string_view bytes) {
  const std::string path = (scratch_dir() / name).string();
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::abort();
  }
  return path;
}

}  // namespace isoslice::fuzz
