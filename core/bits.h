// A set of element ids as a bit per element, with counts per 64-bit word so
// that the members can be numbered (rank): a compact index into arrays kept
// only for the members, at an eighth of a byte an element.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace isoslice {

class RankedBits {
 public:
  /// n elements, none a member.
  void assign(size_t n) {
    size_ = n;
    words_.assign((n + 63) / 64, 0);
    before_.clear();
  }
  void set(size_t i) { words_[i / 64] |= uint64_t{1} << (i % 64); }
  bool test(size_t i) const { return words_[i / 64] >> (i % 64) & 1; }
  size_t size() const { return size_; }

  /// Counts the members per word; after the last set(), before rank().
  void count() {
    before_.assign(words_.size() + 1, 0);
    for (size_t w = 0; w < words_.size(); ++w)
      before_[w + 1] = before_[w] + static_cast<uint32_t>(std::popcount(words_[w]));
  }
  /// Members below i (0 <= i <= size()).
  uint32_t rank(size_t i) const {
    const uint32_t in_word = i % 64 ? static_cast<uint32_t>(std::popcount(words_[i / 64] << (64 - i % 64))) : 0;
    return before_[i / 64] + in_word;
  }
  uint32_t members() const { return before_.back(); }
  /// The first member at or after i, or size() if none.
  size_t next(size_t i) const {
    for (size_t w = i / 64; i < size_; w = i / 64) {
      const uint64_t rest = words_[w] >> (i % 64);
      if (rest) return i + static_cast<size_t>(std::countr_zero(rest));
      i = (w + 1) * 64;
    }
    return size_;
  }
  void release() {
    std::vector<uint64_t>().swap(words_);
    std::vector<uint32_t>().swap(before_);
    size_ = 0;
  }

 private:
  size_t size_ = 0;
  std::vector<uint64_t> words_;
  std::vector<uint32_t> before_;  // members before each word; size words + 1
};

}  // namespace isoslice
