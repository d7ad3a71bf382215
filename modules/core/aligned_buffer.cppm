// Aligned heap storage for weights, gradients, workspaces and replay data: sized once, owned by
// value (a copy is a deep copy; a ScratchBuffer's copy is room of the same size), never resized
// on a hot path.
module;
#include <algorithm>
#include <cstddef>
#include <cstring>
#include <limits>
#include <memory>
#include <new>
#include <span>
#include <type_traits>
#include <utility>

export module sac.core:aligned_buffer;

import :contract;

export namespace sac {

/// Alignment of every AlignedBuffer: one AVX-512 register, also Eigen's EIGEN_MAX_ALIGN_BYTES.
inline constexpr std::size_t buffer_alignment = 64;

/// rows x cols, the element count of a buffer sized by a caller's numbers; throws
/// std::bad_array_new_length (a std::bad_alloc, as std::allocator does) when the product does not
/// fit a size_t, instead of wrapping into a small buffer that later writes would overrun.
[[nodiscard]] inline std::size_t element_count(std::size_t rows, std::size_t cols) {
  if (rows != 0 && cols > std::numeric_limits<std::size_t>::max() / rows) throw std::bad_array_new_length();
  return rows * cols;
}

/// Whether a new AlignedBuffer's elements are zeroed or left for the owner to write first.
enum class Init : bool {
  zero,       ///< every element is 0
  undefined,  ///< elements are written before they are read (the pages stay untouched: a large
              ///< replay buffer then costs memory only as it fills)
};

/// A fixed-size, 64-byte-aligned heap array of trivially copyable T with value semantics.
template <class T>
class AlignedBuffer {
  static_assert(std::is_trivially_copyable_v<T> && std::is_trivially_destructible_v<T>,
                "AlignedBuffer holds trivially copyable values only (floats, integers)");

 public:
  /// An empty buffer.
  AlignedBuffer() = default;
  /// A buffer of `size` elements, zeroed unless `init` is Init::undefined.
  explicit AlignedBuffer(std::size_t size, Init init = Init::zero) : data_(allocate(size)), size_(size) {
    if (init == Init::zero && size > 0) std::memset(data_.get(), 0, size * sizeof(T));
  }
  /// A deep copy.
  AlignedBuffer(const AlignedBuffer& other) : data_(allocate(other.size_)), size_(other.size_) {
    if (size_ > 0) std::memcpy(data_.get(), other.data_.get(), size_ * sizeof(T));
  }
  /// Deep-copy assignment; reuses the storage when the sizes match (no allocation then).
  AlignedBuffer& operator=(const AlignedBuffer& other) {
    if (this == &other) return *this;
    if (size_ != other.size_) {
      data_ = allocate(other.size_);
      size_ = other.size_;
    }
    if (size_ > 0) std::memcpy(data_.get(), other.data_.get(), size_ * sizeof(T));
    return *this;
  }
  /// Moves the storage; the source becomes empty.
  AlignedBuffer(AlignedBuffer&& other) noexcept : data_(std::move(other.data_)), size_(std::exchange(other.size_, 0)) {}
  /// Moves the storage; the source becomes empty.
  AlignedBuffer& operator=(AlignedBuffer&& other) noexcept {
    data_ = std::move(other.data_);
    size_ = std::exchange(other.size_, 0);
    return *this;
  }
  ~AlignedBuffer() = default;

  /// Number of elements.
  [[nodiscard]] std::size_t size() const noexcept { return size_; }
  /// Pointer to the first element (64-byte aligned), or null when empty.
  [[nodiscard]] T* data() noexcept { return data_.get(); }
  /// Pointer to the first element (64-byte aligned), or null when empty.
  [[nodiscard]] const T* data() const noexcept { return data_.get(); }
  /// The elements as a span.
  [[nodiscard]] std::span<T> span() noexcept { return {data_.get(), size_}; }
  /// The elements as a span.
  [[nodiscard]] std::span<const T> span() const noexcept { return {data_.get(), size_}; }
  /// Element i, bounds-checked by contract.
  [[nodiscard]] T& operator[](std::size_t i) {
    expects(i < size_, "AlignedBuffer index out of range");
    return data_[i];
  }
  /// Element i, bounds-checked by contract.
  [[nodiscard]] const T& operator[](std::size_t i) const {
    expects(i < size_, "AlignedBuffer index out of range");
    return data_[i];
  }

 private:
  struct Free {
    void operator()(T* p) const noexcept { ::operator delete(p, std::align_val_t{buffer_alignment}); }
  };
  static std::unique_ptr<T[], Free> allocate(std::size_t size) {
    if (size == 0) return nullptr;
    // Too many elements for the byte count below (and for any allocation): std::allocator's error.
    if (size > (std::numeric_limits<std::size_t>::max() - buffer_alignment) / sizeof(T)) throw std::bad_array_new_length();
    // Round up so SIMD loads past the last element stay inside the allocation.
    const std::size_t bytes = (size * sizeof(T) + buffer_alignment - 1) / buffer_alignment * buffer_alignment;
    return std::unique_ptr<T[], Free>(static_cast<T*>(::operator new(bytes, std::align_val_t{buffer_alignment})));
  }
  std::unique_ptr<T[], Free> data_;
  std::size_t size_ = 0;
};

/// Workspace storage whose contents no one reads across calls (each element is written before it
/// is read, as with Init::undefined): a copy gets room of the same size but not the contents, so
/// a copy that never uses it (a target network's backward workspace) leaves its pages untouched.
template <class T>
class ScratchBuffer {
 public:
  /// An empty buffer.
  ScratchBuffer() = default;
  /// Room for `size` elements, not initialised.
  explicit ScratchBuffer(std::size_t size) : buffer_(size, Init::undefined) {}
  /// Room of the same size, not initialised.
  ScratchBuffer(const ScratchBuffer& other) : buffer_(other.size(), Init::undefined) {}
  /// Room of other's size (the storage kept when the sizes match), not initialised.
  ScratchBuffer& operator=(const ScratchBuffer& other) {
    if (size() != other.size()) buffer_ = AlignedBuffer<T>(other.size(), Init::undefined);
    return *this;
  }
  /// Moves the storage; the source becomes empty.
  ScratchBuffer(ScratchBuffer&&) noexcept = default;
  /// Moves the storage; the source becomes empty.
  ScratchBuffer& operator=(ScratchBuffer&&) noexcept = default;
  ~ScratchBuffer() = default;

  /// Number of elements.
  [[nodiscard]] std::size_t size() const noexcept { return buffer_.size(); }
  /// Pointer to the first element (64-byte aligned), or null when empty.
  [[nodiscard]] T* data() noexcept { return buffer_.data(); }
  /// Pointer to the first element (64-byte aligned), or null when empty.
  [[nodiscard]] const T* data() const noexcept { return buffer_.data(); }

 private:
  AlignedBuffer<T> buffer_;
};

}  // namespace sac
