// The replay buffer: a fixed-capacity ring of transitions (s, a, r, s', terminated), stored
// column by column so a sampled batch is gathered with one contiguous copy per sample, and sampled
// uniformly with the project's RNG into a preallocated batch.
module;
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <utility>

export module sac.rl:replay_buffer;

import sac.core;
import sac.nn;
import :environment;

export namespace sac::rl {

/// A batch of transitions as the update reads it: features are rows, samples are columns.
template <int S, int A, class Scalar = float>
class TransitionBatch {
 public:
  /// Storage for `size` transitions; precondition size >= 1.
  explicit TransitionBatch(nn::Index size)
      : states_(std::size_t(S) * std::size_t(size)),
        actions_(std::size_t(A) * std::size_t(size)),
        rewards_(std::size_t(size)),
        next_states_(std::size_t(S) * std::size_t(size)),
        dones_(std::size_t(size)),
        size_(size) {
    expects(size >= 1, "TransitionBatch: size must be at least 1");
  }
  /// Number of transitions.
  [[nodiscard]] nn::Index size() const noexcept { return size_; }
  /// s, S x B.
  [[nodiscard]] nn::BatchMap<S, Scalar> states() { return nn::batch_map<S>(states_.data(), size_); }
  /// a (policy space, [-1, 1]), A x B.
  [[nodiscard]] nn::BatchMap<A, Scalar> actions() { return nn::batch_map<A>(actions_.data(), size_); }
  /// r, 1 x B.
  [[nodiscard]] nn::BatchMap<1, Scalar> rewards() { return nn::batch_map<1>(rewards_.data(), size_); }
  /// s', S x B.
  [[nodiscard]] nn::BatchMap<S, Scalar> next_states() { return nn::batch_map<S>(next_states_.data(), size_); }
  /// 1 where the transition terminated (no bootstrapping), else 0; 1 x B.
  [[nodiscard]] nn::BatchMap<1, Scalar> dones() { return nn::batch_map<1>(dones_.data(), size_); }
  /// s, read-only.
  [[nodiscard]] nn::ConstBatchMap<S, Scalar> states() const { return nn::batch_map<S>(states_.data(), size_); }
  /// a, read-only.
  [[nodiscard]] nn::ConstBatchMap<A, Scalar> actions() const { return nn::batch_map<A>(actions_.data(), size_); }
  /// r, read-only.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> rewards() const { return nn::batch_map<1>(rewards_.data(), size_); }
  /// s', read-only.
  [[nodiscard]] nn::ConstBatchMap<S, Scalar> next_states() const { return nn::batch_map<S>(next_states_.data(), size_); }
  /// done flags, read-only.
  [[nodiscard]] nn::ConstBatchMap<1, Scalar> dones() const { return nn::batch_map<1>(dones_.data(), size_); }

 private:
  AlignedBuffer<Scalar> states_, actions_, rewards_, next_states_, dones_;
  nn::Index size_;
};

/// A ring of `capacity` transitions; the oldest is overwritten when full.
template <int S, int A>
class ReplayBuffer {
 public:
  /// Bytes one transition occupies: s and s' (S floats each), a (A floats), r (a float) and the
  /// terminated flag (one byte). Pendulum (S=3, A=1): 33 bytes, so 1M transitions take 33 MB.
  static constexpr std::size_t bytes_per_transition = sizeof(float) * (2 * S + A + 1) + 1;

  /// An empty buffer for `capacity` transitions (the tutorial's default is 1,000,000). Memory is
  /// reserved, not touched: pages count towards the process's memory only as they fill. Throws
  /// std::bad_alloc when it cannot be reserved (make_trainer returns that as an Error).
  explicit ReplayBuffer(std::size_t capacity = 1'000'000)
      : states_(element_count(S, capacity), Init::undefined),
        actions_(element_count(A, capacity), Init::undefined),
        rewards_(capacity, Init::undefined),
        next_states_(element_count(S, capacity), Init::undefined),
        terminated_(capacity, Init::undefined),
        capacity_(capacity) {
    expects(capacity >= 1, "ReplayBuffer: capacity must be at least 1");
  }
  /// A deep copy.
  ReplayBuffer(const ReplayBuffer&) = default;
  /// A deep copy.
  ReplayBuffer& operator=(const ReplayBuffer&) = default;
  /// Takes the storage; `other` is left empty with capacity 0 (its counters went with its storage:
  /// kept, they let it read and write storage it no longer had).
  ReplayBuffer(ReplayBuffer&& other) noexcept
      : states_(std::move(other.states_)),
        actions_(std::move(other.actions_)),
        rewards_(std::move(other.rewards_)),
        next_states_(std::move(other.next_states_)),
        terminated_(std::move(other.terminated_)),
        capacity_(std::exchange(other.capacity_, 0)),
        size_(std::exchange(other.size_, 0)),
        next_(std::exchange(other.next_, 0)) {}
  /// Takes the storage, as the move constructor.
  ReplayBuffer& operator=(ReplayBuffer&& other) noexcept {
    states_ = std::move(other.states_);
    actions_ = std::move(other.actions_);
    rewards_ = std::move(other.rewards_);
    next_states_ = std::move(other.next_states_);
    terminated_ = std::move(other.terminated_);
    capacity_ = std::exchange(other.capacity_, 0);
    size_ = std::exchange(other.size_, 0);
    next_ = std::exchange(other.next_, 0);
    return *this;
  }

  /// Stores one transition (the action in the policy's [-1, 1] space, as the tutorial does);
  /// precondition: the buffer has storage (not moved from).
  void add(const Observation<S>& state, const Action<A>& action, float reward, const Observation<S>& next_state,
           bool terminated) {
    expects(capacity_ > 0, "ReplayBuffer::add: the buffer was moved from (it has no storage)");
    std::memcpy(states_.data() + next_ * S, state.data(), sizeof(float) * S);
    std::memcpy(actions_.data() + next_ * A, action.data(), sizeof(float) * A);
    rewards_.data()[next_] = reward;
    std::memcpy(next_states_.data() + next_ * S, next_state.data(), sizeof(float) * S);
    terminated_.data()[next_] = terminated ? 1 : 0;
    next_ = next_ + 1 == capacity_ ? 0 : next_ + 1;
    if (size_ < capacity_) ++size_;
  }

  /// A transition of other sizes than S and A: refused at compile time, naming the mismatch
  /// (without this overload, its conversion to the buffer's sizes fails with Eigen's message).
  template <int N, int M, int N2>
    requires(N != S || M != A || N2 != S)
  void add(const Observation<N>&, const Action<M>&, float, const Observation<N2>&, bool) {
    static_assert(N == S && N2 == S, "SAC_BUFFER_STATE_SIZE_MISMATCH: ReplayBuffer<S, A>::add takes states of size S");
    static_assert(M == A, "SAC_BUFFER_ACTION_SIZE_MISMATCH: ReplayBuffer<S, A>::add takes actions of size A");
  }

  /// Fills `batch` with batch.size() transitions drawn uniformly with replacement (as the
  /// tutorial's np.random.randint); precondition: the buffer is not empty.
  template <class Scalar>
  void sample(Rng& rng, TransitionBatch<S, A, Scalar>& batch) const {
    expects(size_ > 0, "ReplayBuffer::sample: the buffer is empty");
    // The indices are drawn in order, `ahead` of the copies, and each one's entries fetched into
    // the cache when drawn, so that the random reads overlap instead of waiting one by one.
    constexpr nn::Index ahead = 8;
    std::array<std::size_t, ahead> drawn{};
    const nn::Index n = batch.size();
    auto draw = [&](nn::Index i) {
      const std::size_t k = static_cast<std::size_t>(rng.below(size_));
      drawn[std::size_t(i % ahead)] = k;
      prefetch(k);
    };
    for (nn::Index i = 0; i < ahead && i < n; ++i) draw(i);
    for (nn::Index i = 0; i < n; ++i) {
      const std::size_t k = drawn[std::size_t(i % ahead)];
      if (i + ahead < n) draw(i + ahead);
      gather(k, batch, i);
    }
  }
  /// Copies transition k (0 = oldest stored slot order, i.e. ring index) into column i of batch.
  template <class Scalar>
  void gather(std::size_t k, TransitionBatch<S, A, Scalar>& batch, nn::Index i) const {
    expects(k < size_, "ReplayBuffer::gather: index out of range");
    for (int j = 0; j < S; ++j) batch.states()(j, i) = Scalar(states_.data()[k * S + std::size_t(j)]);
    for (int j = 0; j < A; ++j) batch.actions()(j, i) = Scalar(actions_.data()[k * A + std::size_t(j)]);
    batch.rewards()(0, i) = Scalar(rewards_.data()[k]);
    for (int j = 0; j < S; ++j) batch.next_states()(j, i) = Scalar(next_states_.data()[k * S + std::size_t(j)]);
    batch.dones()(0, i) = Scalar(terminated_.data()[k]);
  }

  /// Transitions stored.
  [[nodiscard]] std::size_t size() const noexcept { return size_; }
  /// Transitions it can hold.
  [[nodiscard]] std::size_t capacity() const noexcept { return capacity_; }
  /// Ring slot the next add() writes.
  [[nodiscard]] std::size_t next_index() const noexcept { return next_; }
  /// Bytes reserved for the contents.
  [[nodiscard]] std::size_t reserved_bytes() const noexcept { return capacity_ * bytes_per_transition; }

  /// Forgets every transition (the memory stays reserved); the next add() writes slot 0.
  void clear() noexcept {
    size_ = 0;
    next_ = 0;
  }

  /// Replaces the contents (from a checkpoint): `size` transitions in ring slots [0, size), the
  /// next write at `next`. The arrays must hold size x S, size x A, size, size x S and size values.
  [[nodiscard]] Expected<void> restore(std::span<const float> states, std::span<const float> actions,
                                       std::span<const float> rewards, std::span<const float> next_states,
                                       std::span<const std::uint8_t> terminated, std::size_t size, std::size_t next) {
    if (size > capacity_ || next >= capacity_ || (size < capacity_ && next != size)) {
      return fail(ErrorCode::mismatch, "replay buffer: stored size/next do not fit this capacity");
    }
    if (states.size() != size * S || actions.size() != size * A || rewards.size() != size ||
        next_states.size() != size * S || terminated.size() != size) {
      return fail(ErrorCode::mismatch, "replay buffer: array lengths do not match the stored size");
    }
    std::memcpy(states_.data(), states.data(), states.size_bytes());
    std::memcpy(actions_.data(), actions.data(), actions.size_bytes());
    std::memcpy(rewards_.data(), rewards.data(), rewards.size_bytes());
    std::memcpy(next_states_.data(), next_states.data(), next_states.size_bytes());
    std::memcpy(terminated_.data(), terminated.data(), terminated.size_bytes());
    size_ = size;
    next_ = next;
    return ok();
  }

  /// Raw column arrays, for checkpoints: states (S x capacity), actions, rewards, next states, flags.
  [[nodiscard]] std::span<const float> raw_states() const noexcept { return states_.span().first(size_ * S); }
  /// See raw_states().
  [[nodiscard]] std::span<const float> raw_actions() const noexcept { return actions_.span().first(size_ * A); }
  /// See raw_states().
  [[nodiscard]] std::span<const float> raw_rewards() const noexcept { return rewards_.span().first(size_); }
  /// See raw_states().
  [[nodiscard]] std::span<const float> raw_next_states() const noexcept { return next_states_.span().first(size_ * S); }
  /// See raw_states().
  [[nodiscard]] std::span<const std::uint8_t> raw_terminated() const noexcept { return terminated_.span().first(size_); }

 private:
  // Asks for transition k's entries in every array (a hint: no effect on the results).
  void prefetch(std::size_t k) const noexcept {
    const auto line = [](const void* first, std::size_t bytes) {  // every 64-byte line the entry touches
      const auto* p = static_cast<const char*>(first);
      const std::size_t skew = reinterpret_cast<std::uintptr_t>(p) % 64;
      for (std::size_t at = 0; at < skew + bytes; at += 64) __builtin_prefetch(p - skew + at);
    };
    line(states_.data() + k * S, sizeof(float) * S);
    line(actions_.data() + k * A, sizeof(float) * A);
    __builtin_prefetch(rewards_.data() + k);
    line(next_states_.data() + k * S, sizeof(float) * S);
    __builtin_prefetch(terminated_.data() + k);
  }

  AlignedBuffer<float> states_, actions_, rewards_, next_states_;
  AlignedBuffer<std::uint8_t> terminated_;
  std::size_t capacity_;
  std::size_t size_ = 0;
  std::size_t next_ = 0;
};

}  // namespace sac::rl
