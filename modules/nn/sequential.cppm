// Networks composed at compile time. Sequential<Scalar, Activation, Dense<I0, O0>, Dense<I1, O1>...>
// checks that the sizes chain, keeps every layer's parameters in ONE contiguous array (so Adam,
// Polyak averaging, checkpoints and hashing see a flat span) and preallocates every workspace for
// a maximum batch, so forward and backward never allocate. Mlp<In, Out, Hidden<H...>> is the usual
// spelling: In -> H... -> Out with the activation after every hidden layer and a linear output.
module;
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <optional>
#include <span>
#include <string_view>
#include <type_traits>
#include <utility>

export module sac.nn:sequential;

import sac.core;
import :eigen;
import :linear;
import :activation;
import :small_gemm;

export namespace sac::nn {

/// The shape of one fully connected layer in a Sequential: In inputs, Out outputs.
template <int In, int Out>
struct Dense {
  static constexpr int in = In;    ///< input features
  static constexpr int out = Out;  ///< output features
};

/// Hidden layer widths of an Mlp, e.g. Hidden<256, 256> (the tutorial's default).
template <int... H>
struct Hidden {
  static constexpr std::size_t count = sizeof...(H);  ///< number of hidden layers
};

/// How a Sequential computes the products of its hidden-by-hidden layers (In and Out multiples
/// of 16: LinearKernel::takes_bf16); the other layers' products are float32 either way.
enum class Products : std::uint8_t {
  float32,   ///< float operands and sums (the default)
  bfloat16,  ///< operands rounded to bfloat16, sums in float (AVX512-BF16): forwards of tiled_batch columns or more (gemm_bf16) and of one column (act's state: gemm_dot_bf16), and every backward
};

/// The name of `p` in option files, checkpoints and flags: "float32" or "bfloat16".
[[nodiscard]] constexpr std::string_view products_name(Products p) noexcept {
  return p == Products::float32 ? "float32" : "bfloat16";
}
/// The Products named `name` (products_name's inverse), or nothing for any other name.
[[nodiscard]] constexpr std::optional<Products> parse_products(std::string_view name) noexcept {
  if (name == products_name(Products::float32)) return Products::float32;
  if (name == products_name(Products::bfloat16)) return Products::bfloat16;
  return std::nullopt;
}

/// A stack of fully connected layers with `Activation` after all but the last.
template <class Scalar, class Activation, class... Layers>
class Sequential {
  static_assert(sizeof...(Layers) >= 1, "SAC_SEQUENTIAL_NEEDS_A_LAYER: a Sequential needs at least one Dense layer");
  static constexpr std::size_t L = sizeof...(Layers);
  static constexpr std::array<int, L> ins{Layers::in...};
  static constexpr std::array<int, L> outs{Layers::out...};
  static constexpr bool chains = [] {
    for (std::size_t l = 1; l < L; ++l) {
      if (ins[l] != outs[l - 1]) return false;
    }
    return true;
  }();
  static_assert(chains,
                "SAC_LAYERS_DO_NOT_CHAIN: each Dense layer's input size must equal the previous layer's output size");

 public:
  using ScalarType = Scalar;  ///< the type of every parameter and activation
  static constexpr std::array<int, L> layer_inputs = ins;    ///< input size of each layer
  static constexpr std::array<int, L> layer_outputs = outs;  ///< output size of each layer
  static constexpr int in = ins[0];               ///< input features
  static constexpr int out = outs[L - 1];         ///< output features
  static constexpr std::size_t layer_count = L;   ///< number of Dense layers
  /// The kernel (sizes and maths) of layer l.
  template <std::size_t l>
  using Kernel = LinearKernel<ins[l], outs[l], Scalar>;
  /// Where layer l's [W | b] starts in parameters(); offsets[L] is the total count.
  static constexpr std::array<std::size_t, L + 1> offsets = [] {
    std::array<std::size_t, L + 1> o{};
    for (std::size_t l = 0; l < L; ++l) o[l + 1] = o[l] + std::size_t(ins[l]) * outs[l] + outs[l];
    return o;
  }();
  static constexpr std::size_t parameter_count = offsets[L];  ///< all weights and biases
  /// Where layer l's column-major copy of W starts in the staging workspace (layers whose forward
  /// takes one; the others take no room), room enough for its lane-major copy where the layer
  /// takes one (LinearKernel::forward_takes_lanes: 1 KB more); column_offsets[L] is its size.
  static constexpr std::array<std::size_t, L + 1> column_offsets = [] {
    constexpr std::array<bool, L> takes{LinearKernel<Layers::in, Layers::out, Scalar>::stages_columns...};
    constexpr std::array<bool, L> lanes{LinearKernel<Layers::in, Layers::out, Scalar>::forward_takes_lanes...};
    std::array<std::size_t, L + 1> o{};
    for (std::size_t l = 0; l < L; ++l) {
      const std::size_t room = lanes[l] ? std::size_t(lane_columns_size(outs[l], ins[l])) : std::size_t(ins[l]) * outs[l];
      o[l + 1] = o[l] + (takes[l] ? room : 0);
    }
    return o;
  }();
  /// Batches of at least this many columns go through the tiled kernel, for which load() copies
  /// every such layer's W column-major (about 5 us at 256 x 256) unless the copy of the parameters
  /// as they are is still there; smaller ones go through
  /// Eigen on W as it is, and a batch of one column (act's single state) by dot products on W as
  /// it is (LinearKernel::forward_takes_dots), except the narrow input layers in both cases
  /// (LinearKernel::columns_at_any_batch). From the second one-column load with the same
  /// parameters on, a ReLU network's hidden layers read W through a lane-major copy instead, made
  /// then (to_lane_columns, about as long as the tiled copy), that skips the columns its zero
  /// inputs multiply (gemm_lanes): the same bits. With Products::bfloat16 the layers that take it use
  /// gemm_bf16 for the tiled batches and gemm_dot_bf16 for one column, and Eigen in float32 for
  /// the batches in between. Which one serves depends only on the batch loaded,
  /// never on how its columns are split, so forward_columns() keeps forward()'s bits.
  static constexpr Index tiled_batch = 32;
  /// Where layer l's bfloat16 copies of W start in their workspace, in words of two entries
  /// (Products::bfloat16): the forward's (pack_forward_pairs), then the backward's (W^T's), each
  /// of In x Out / 2 words; layers that take no bfloat16 products take no room.
  static constexpr std::array<std::size_t, L + 1> pair_offsets = [] {
    constexpr std::array<bool, L> takes{LinearKernel<Layers::in, Layers::out, Scalar>::takes_bf16...};
    std::array<std::size_t, L + 1> o{};
    for (std::size_t l = 0; l < L; ++l) o[l + 1] = o[l] + (takes[l] ? std::size_t(ins[l]) * outs[l] : 0);
    return o;
  }();
  /// Multiply-adds of one sample through the layers (the FLOP count of a forward is twice this).
  static constexpr std::size_t macs_per_sample = [] {
    std::size_t m = 0;
    for (std::size_t l = 0; l < L; ++l) m += std::size_t(ins[l]) * outs[l];
    return m;
  }();

  /// A network initialised layer by layer as PyTorch's nn.Linear, with workspaces for batches of
  /// up to `max_batch` samples.
  Sequential(Rng& rng, Index max_batch)
      : params_(parameter_count),
        grads_(parameter_count),
        input_(element_count(in, std::size_t(max_batch))),  // (throws std::bad_alloc rather than wrap)
        grad_a_(element_count(widest, std::size_t(max_batch))),
        grad_b_(element_count(widest, std::size_t(max_batch))),
        grad_x_(element_count(in, std::size_t(max_batch))),
        w_columns_(column_offsets[L]),
        max_batch_(max_batch) {
    expects(max_batch >= 1, "Sequential: max_batch must be at least 1");
    for (std::size_t l = 0; l < L; ++l) acts_[l] = AlignedBuffer<Scalar>(element_count(outs[l], std::size_t(max_batch)));
    if constexpr (any_skips()) {  // two rooms: the second for a weight step on the helper thread
      zero_rows_ = ScratchBuffer<std::uint64_t>(2 * std::size_t(row_set_words(widest)));
      zero_row_dy_ = ScratchBuffer<Scalar>(2 * element_count(widest, std::size_t(max_batch)));
      zero_row_w_ = ScratchBuffer<Scalar>(skipped_weights());
    }
    init_layers(rng, std::make_index_sequence<L>{});
  }

  /// Sets how the hidden-by-hidden layers' products are computed from the next load() on
  /// (Products::float32 until then). bfloat16 needs bf16_gemm_available; its workspaces are
  /// allocated here, on the first call that asks for it.
  void set_products(Products p) {
    expects(p == Products::float32 || bf16_gemm_available,
            "Sequential::set_products: bfloat16 products need a build with AVX512-BF16 (bf16_gemm_available)");
    products_ = p;
    if (p == Products::bfloat16 && pair_offsets[L] > 0 && w_pairs_.size() == 0) {
      const std::size_t wide = std::size_t(widest > in ? widest : in), half = std::size_t(max_batch_ + 1) / 2;
      w_pairs_ = AlignedBuffer<std::uint32_t>(pair_offsets[L]);
      x_pairs_ = ScratchBuffer<std::uint32_t>(wide * half);
      dw_x_pairs_ = ScratchBuffer<std::uint32_t>(wide * half);
      dw_dy_pairs_ = ScratchBuffer<std::uint32_t>(wide * half);
      dy_pairs_ = ScratchBuffer<std::uint32_t>(wide * half);
      dot_pairs_ = AlignedBuffer<std::uint32_t>(pair_offsets[L] / 2);
    }
  }
  /// How the hidden-by-hidden layers' products are computed.
  [[nodiscard]] Products products() const noexcept { return products_; }

  /// The largest batch the workspaces hold.
  [[nodiscard]] Index max_batch() const noexcept { return max_batch_; }
  /// Whether one-column forwards now read the hidden layers' W through the lane-major copy that
  /// skips zero inputs (from the second one-column load with the same parameters on, where the
  /// layers take it and W is finite; float32 products).
  [[nodiscard]] bool reads_lane_copy() const noexcept { return lanes_ == LaneCopy::fresh && products_ == Products::float32; }

  /// All parameters, flat: layer 0's W (row by row) and b, then layer 1's, ... Writable until the
  /// next forward or backward: this call (as weight() and bias()) marks the copies of W that
  /// forwards and backwards keep across calls (column-major, lane-major, bfloat16 pairs) out of
  /// date, so write through a span taken after the last of them. A forward or backward that finds
  /// the first or the last parameter changed while copies are kept is a contract violation (a
  /// write through an older span, as an optimiser's step would make).
  [[nodiscard]] std::span<Scalar> parameters() noexcept {
    mark_written();
    return params_.span();
  }
  /// All parameters, flat.
  [[nodiscard]] std::span<const Scalar> parameters() const noexcept { return params_.span(); }
  /// Whether the network was moved from: it holds no parameters or workspaces, so a forward or
  /// backward would read none (the agents check it at act and update).
  [[nodiscard]] bool moved_from() const noexcept { return params_.size() == 0; }
  /// All gradients from the last backward, in the layout of parameters().
  [[nodiscard]] std::span<const Scalar> gradients() const noexcept { return grads_.span(); }
  /// Layer l's weight matrix.
  template <std::size_t l>
  [[nodiscard]] auto weight() {
    mark_written();
    return Kernel<l>::weight(params_.data() + offsets[l]);
  }
  /// Layer l's bias.
  template <std::size_t l>
  [[nodiscard]] auto bias() {
    mark_written();
    return Kernel<l>::bias(params_.data() + offsets[l]);
  }

  /// Runs the batch x (in x B, B <= max_batch) through the network and returns the output
  /// (out x B), a view into a workspace valid until the next forward.
  template <class X>
  ConstBatchMap<out, Scalar> forward(const MatrixBase<X>& x) {
    load(x);
    forward_columns(0, batch_);
    return output();
  }
  /// Copies the batch x (in x B, B <= max_batch) into the input workspace, for forward_columns().
  /// With a two-thread runner the copies of W that a tiled batch's forward reads are made on both
  /// threads, each writing half of a wide layer's rows (the same copies; stage_split says which).
  template <class X>
  void load(const MatrixBase<X>& x, PairRunner* runner = nullptr) {
    const Index batch = x.cols();
    expects(batch >= 1 && batch <= max_batch_, "Sequential::forward: batch size must be in [1, max_batch]");
    if constexpr (require_rows<in, X>()) batch_map<in>(input_.data(), batch) = x;
    batch_ = batch;
    loaded_ = batch;
    stage_weights(runner);
  }
  /// Loads two batches side by side: x (B columns) at column 0 and x2 at column pair_offset(B),
  /// for forward_columns() on each (at once on two threads). The batch is then x's: output() and
  /// backward() refer to it; output_columns() reads x2's outputs. Needs pair_offset(B) + B2 <= max_batch.
  /// A two-thread runner shares the copies of W between its threads, as load() says.
  template <class X, class X2>
  void load_pair(const MatrixBase<X>& x, const MatrixBase<X2>& x2, PairRunner* runner = nullptr) {
    const Index b = x.cols(), b2 = x2.cols(), second = pair_offset(b);
    expects(b >= 1 && b2 >= 1 && second + b2 <= max_batch_, "Sequential::load_pair: the two batches must fit in max_batch");
    if constexpr (require_rows<in, X>()) batch_map<in>(input_.data(), b) = x;
    if constexpr (require_rows<in, X2>()) batch_map<in>(input_.data() + std::size_t(in) * std::size_t(second), b2) = x2;
    batch_ = b;
    loaded_ = second + b2;
    stage_weights(runner);
  }
  /// Where load_pair() puts the second batch after a first of b columns: the next multiple of column_alignment.
  [[nodiscard]] static constexpr Index pair_offset(Index b) noexcept {
    return (b + column_alignment - 1) / column_alignment * column_alignment;
  }
  /// Runs columns [begin, begin + count) of the loaded batch (or of one of load_pair()'s two)
  /// through the network. Column ranges are independent (two threads may run two of them at once)
  /// and give the bits of forward(); `begin` must be a multiple of column_alignment so that every
  /// workspace view stays aligned. The weights are those at the last load: the parameters must not
  /// change between load() (or load_pair()) and forward_columns().
  void forward_columns(Index begin, Index count) {
    const bool first = begin < batch_;
    expects(begin % column_alignment == 0 && begin >= 0 && count >= 0 && begin + count <= (first ? batch_ : loaded_),
            "Sequential::forward_columns: the range must lie in one loaded batch and start at a multiple of column_alignment");
    const Index loaded = first ? batch_ : second_batch();
    if (count > 0) forward_layers(begin, count, loaded >= tiled_batch, loaded == 1, std::make_index_sequence<L>{});
  }
  /// Column ranges start at multiples of this: 16 columns of any row count are whole cache lines.
  static constexpr Index column_alignment = 16;
  /// f(begin, count) over columns [0, b), or over two ranges at once on a two-thread runner: the
  /// second starts at a multiple of column_alignment near b / 2, so both suit forward_columns().
  template <class F>
  static void split_columns(Index b, PairRunner* runner, F&& f) {
    const Index half = b / 2 / column_alignment * column_alignment;
    if (runner == nullptr || runner->threads() == 1 || half == 0) {
      f(Index(0), b);
    } else {
      runner->run([&] { f(Index(0), half); }, [&] { f(half, b - half); });
    }
  }
  /// The output of the last forward.
  [[nodiscard]] ConstBatchMap<out, Scalar> output() const { return batch_map<out>(acts_[L - 1].data(), batch_); }
  /// Columns [begin, begin + count) of the output workspace (load_pair()'s second batch, for one).
  [[nodiscard]] ConstBatchMap<out, Scalar> output_columns(Index begin, Index count) const {
    expects(begin >= 0 && count >= 0 && begin + count <= loaded_, "Sequential::output_columns: the range must lie in the loaded columns");
    return batch_map<out>(acts_[L - 1].data() + std::size_t(out) * std::size_t(begin), count);
  }

  /// Given dL/dy for the last forward's batch, stores dL/dparameters in gradients().
  template <class DY>
  void backward(const MatrixBase<DY>& dy) {
    backward_impl<true, false>(dy);
  }
  /// backward() on two threads with the same bits: layer l's weight gradient dW_l = g_l x_l^T on
  /// the helper while this thread computes g_(l-1) = f'(x_l) * W_l^T g_l for the layer below.
  template <class DY>
  void backward(const MatrixBase<DY>& dy, PairRunner& runner) {
    if (runner.threads() == 1) return backward(dy);
    start_backward(dy);
    backward_pipelined(runner, std::make_index_sequence<L>{});
    backward_pairs_made();
  }
  /// Given dL/dy, stores dL/dparameters and returns dL/dx (a workspace view).
  template <class DY>
  ConstBatchMap<in, Scalar> backward_with_input(const MatrixBase<DY>& dy) {
    backward_impl<true, true>(dy);
    return batch_map<in>(std::as_const(grad_x_).data(), batch_);
  }
  /// dL/dx from the last backward_with_input, backward_input or backward_input_columns.
  [[nodiscard]] ConstBatchMap<in, Scalar> input_gradient() const { return batch_map<in>(grad_x_.data(), grad_x_columns_); }
  /// Given dL/dy, returns dL/dx only: gradients() is left untouched and no weight gradient is
  /// computed (the actor's gradient through the critic).
  template <class DY>
  ConstBatchMap<in, Scalar> backward_input(const MatrixBase<DY>& dy) {
    backward_impl<false, true>(dy);
    return batch_map<in>(std::as_const(grad_x_).data(), batch_);
  }
  /// backward_input() for some columns of the last forward's batch: column j of dy (out x n) is
  /// dL/dy of column columns[j], and column j of the result (in x n, a workspace view) is dL/dx of
  /// that column. The other columns cost nothing: the actor's gradient through the smaller of two
  /// critics, where each critic is the smaller on about half the batch. Where the tiled kernels
  /// serve every layer (float, AVX-512 or AVX2) each column has the bits backward_input() gives it; Eigen's
  /// products may round a column differently for another column count.
  template <class DY>
  ConstBatchMap<in, Scalar> backward_input_columns(const MatrixBase<DY>& dy, std::span<const Index> columns) {
    const Index n = Index(columns.size());
    expects(dy.cols() == n && n <= batch_, "Sequential::backward_input_columns: dy needs one column per listed column, at most the batch");
    for (const Index c : columns) {
      expects(c >= 0 && c < batch_, "Sequential::backward_input_columns: a column lies outside the last forward's batch");
    }
    check_unchanged();
    if constexpr (require_gradient_rows<DY>()) batch_map<out>(grad_buffer<L - 1>(), n) = dy;
    input_layers(n, columns.data(), std::make_index_sequence<L>{});
    backward_pairs_made();
    grad_x_columns_ = n;
    return batch_map<in>(std::as_const(grad_x_).data(), n);
  }

 private:
  static constexpr int widest = [] {
    int w = 0;
    for (int o : outs) w = o > w ? o : w;
    return w;
  }();

  // Whether layer l's backward leaves out the rows of its output gradient that are zero throughout
  // the batch (ZeroRowRoom): a hidden layer whose output goes through a ReLU, which switches some
  // units off for a whole batch (in SAC's Pendulum run, about a quarter of the second hidden
  // layer's from step 10000 on), where the tiled kernel computes its products (float32 products).
  template <std::size_t l>
  static constexpr bool skips_zero_rows() {
    return l + 1 < L && std::is_same_v<Activation, Relu> && Kernel<l>::skips_zero_rows;
  }
  // Whether some layer skips_zero_rows.
  static constexpr bool any_skips() {
    return []<std::size_t... I>(std::index_sequence<I...>) { return (skips_zero_rows<I>() || ...); }(std::make_index_sequence<L>{});
  }
  // Floats of the input steps' gathered rows of W: the largest W of a layer that skips_zero_rows.
  static constexpr std::size_t skipped_weights() {
    return []<std::size_t... I>(std::index_sequence<I...>) {
      std::size_t most = 0;
      ((most = skips_zero_rows<I>() && Kernel<I>::weight_count > most ? Kernel<I>::weight_count : most), ...);
      return most;
    }(std::make_index_sequence<L>{});
  }
  // Layer l's room for this backward's weight and input steps (the first of the two rooms) or,
  // when `helper`, for a weight step on the helper thread only (the second: its row set and dy's
  // rows, no W). Filled from the layer's output gradient (n columns: the batch's, or the gathered
  // ones); null where the layer does not skip zero rows, the products are bfloat16 (their kernels
  // take no room) or no step would read it (layer 0's input step takes none). The steps only read
  // it (the input step writes W's kept rows into room.w, which the weight step never reads).
  template <std::size_t l, bool WeightStep>
  const ZeroRowRoom* fill_zero_row_room(Index n, ZeroRowRoom& room, bool helper = false) {
    if constexpr (skips_zero_rows<l>() && (WeightStep || l > 0)) {
      if (products_ != Products::float32) return nullptr;
      const std::size_t words = std::size_t(row_set_words(widest)), floats = element_count(widest, std::size_t(max_batch_));
      room = {.rows = zero_rows_.data() + (helper ? words : 0),
              .dy = zero_row_dy_.data() + (helper ? floats : 0),
              .w = helper ? nullptr : zero_row_w_.data()};
      Kernel<l>::leave_out_zero_rows(params_.data() + offsets[l], output_gradient<l>(n), room);
      return &room;
    } else {
      (void)n, (void)room, (void)helper;
      return nullptr;
    }
  }
  // Layer l's output gradient in the backward's buffers: n columns (the batch's, or gathered).
  template <std::size_t l>
  ConstBatchMap<outs[l], Scalar> output_gradient(Index n) const {
    return batch_map<outs[l]>(grad_buffer_c<l>(), n);
  }

  template <std::size_t... I>
  void init_layers(Rng& rng, std::index_sequence<I...>) {
    (Kernel<I>::initialize(params_.data() + offsets[I], rng), ...);
  }
  template <std::size_t l>
  [[nodiscard]] const Scalar* layer_input() const {
    if constexpr (l == 0) {
      return input_.data();
    } else {
      return acts_[l - 1].data();
    }
  }
  // Layer by layer over the columns: through the tiled kernel for a `tiled` batch, by dot
  // products for a batch of `one` column, else through Eigen (each layer where its kernel can).
  template <std::size_t... I>
  void forward_layers(Index begin, Index count, bool tiled, bool one, std::index_sequence<I...>) {
    (forward_layer<I>(begin, count, tiled, one), ...);
  }
  template <std::size_t l>
  void forward_layer(Index begin, Index count, bool tiled, bool one) {
    BatchMap<outs[l], Scalar> y = batch_map<outs[l]>(acts_[l].data() + outs[l] * begin, count);
    using F = std::conditional_t<l + 1 < L, Activation, Identity>;  // a linear output layer
    if constexpr (Kernel<l>::takes_bf16) {
      // x's columns [begin, begin + count) into x_pairs_ from column begin on
      std::uint32_t* const x_pairs = staged_bf16_ ? x_pairs_.data() + std::size_t(ins[l] / 2) * std::size_t(begin) : nullptr;
      if (staged_bf16_ && tiled) {
        Kernel<l>::template forward_bf16<F>(params_.data() + offsets[l], w_pairs_.data() + pair_offsets[l],
                                            batch_map<ins[l]>(layer_input<l>() + ins[l] * begin, count), x_pairs, y);
        return;
      }
      if (staged_bf16_ && one) {
        Kernel<l>::template forward_dots_bf16<F>(params_.data() + offsets[l], dot_pairs_.data() + pair_offsets[l] / 2,
                                                 batch_map<ins[l]>(layer_input<l>() + ins[l] * begin, count), x_pairs, y);
        return;
      }
    }
    if constexpr (uses_lanes<l>()) {
      if (one && lanes_ == LaneCopy::fresh) {
        Kernel<l>::template forward_lanes<F>(params_.data() + offsets[l], w_columns_.data() + column_offsets[l],
                                             batch_map<ins[l]>(layer_input<l>() + ins[l] * begin, count), y);
        return;
      }
    }
    const Scalar* w_columns = uses_columns<l>(tiled) ? w_columns_.data() + column_offsets[l] : nullptr;
    Kernel<l>::template forward<F>(params_.data() + offsets[l], w_columns, batch_map<ins[l]>(layer_input<l>() + ins[l] * begin, count), y,
                                   one);
  }
  // Copies W column-major for every layer whose forward will take it: all such layers when a loaded
  // batch has tiled_batch columns or more, else the narrow input layers only; with bfloat16
  // products a tiled batch takes W's pairs instead, and a batch of one column W's row-major pairs.
  // Every copy is kept until the parameters are next handed out for writing (or, for the tiled
  // float copy, until the lane-major copy takes its room), and made only when it is not there: in
  // an update the critics' copies made for the actor step serve the next update's critic step,
  // and on one thread the policy's copies for step 1's s' serve step 3's s.
  void stage_weights(PairRunner* runner = nullptr) {
    const bool checked = check_unchanged();
    staged_bf16_ = products_ == Products::bfloat16;
    const bool dots = staged_bf16_ && !dot_pairs_fresh_ && (batch_ == 1 || second_batch() == 1);
    const bool tiled = batch_ >= tiled_batch || second_batch() >= tiled_batch;
    stage_layers(tiled, dots, runner, std::make_index_sequence<L>{});
    narrow_columns_fresh_ = true;
    dot_pairs_fresh_ = dot_pairs_fresh_ || dots;
    if (tiled) (staged_bf16_ ? forward_pairs_fresh_ : tiled_columns_fresh_) = true;
    if constexpr (any_lanes()) {
      if (tiled && !staged_bf16_) lanes_ = LaneCopy::stale;  // the tiled copy holds the same room
      if (!staged_bf16_ && batch_ == 1 && loaded_ == 1) {
        if (lanes_ == LaneCopy::stale) {
          lanes_ = LaneCopy::asked_once;  // the first one-column forward since a write reads W as it is
        } else if (lanes_ == LaneCopy::asked_once) {
          lanes_ = stage_lanes(std::make_index_sequence<L>{}) ? LaneCopy::fresh : LaneCopy::not_finite;
          tiled_columns_fresh_ = false;  // the lane copy took the tiled copy's room
        }
      }
    }
    if (!checked) sample_parameters();  // (a passed check found them as they were)
  }
  // Whether layer l's one-column forward can read W through its lane-major copy (forward_lanes):
  // a hidden layer whose input is a ReLU's output, so about half zeros, with room for the copy in
  // w_columns_ (which the tiled copy of the same layer shares: both are W's, in other orders).
  template <std::size_t l>
  static constexpr bool uses_lanes() {
    return l >= 1 && std::is_same_v<Activation, Relu> && Kernel<l>::forward_takes_lanes && Kernel<l>::stages_columns;
  }
  // Whether some layer uses_lanes.
  static constexpr bool any_lanes() {
    return []<std::size_t... I>(std::index_sequence<I...>) { return (uses_lanes<I>() || ...); }(std::make_index_sequence<L>{});
  }
  // Copies W lane-major into w_columns_ for every layer that uses_lanes; false if some W is not finite.
  template <std::size_t... I>
  bool stage_lanes(std::index_sequence<I...>) {
    bool finite = true;
    ((finite = stage_lane<I>() && finite), ...);
    return finite;
  }
  template <std::size_t l>
  bool stage_lane() {
    if constexpr (uses_lanes<l>()) {
      return to_lane_columns(outs[l], ins[l], params_.data() + offsets[l], w_columns_.data() + column_offsets[l]);
    } else {
      return true;
    }
  }
  // Whether a copy of W made from the parameters may be kept now (some layer makes copies at all).
  [[nodiscard]] bool keeps_copies() const noexcept {
    constexpr bool makes_copies = []<std::size_t... I>(std::index_sequence<I...>) {
      return (Kernel<I>::stages_columns || ...);  // every copy of W is made under stages_columns
    }(std::make_index_sequence<L>{});
    return makes_copies && (narrow_columns_fresh_ || tiled_columns_fresh_ || forward_pairs_fresh_ || backward_pairs_fresh_ ||
                            dot_pairs_fresh_ || lanes_ == LaneCopy::fresh);
  }
  // The first and the last parameter (layer 0's W(0, 0), the output layer's last bias), into `out`.
  void sample_into(std::array<Scalar, 2>& out) const noexcept {
    out[0] = params_.data()[0];
    out[1] = params_.data()[parameter_count - 1];
  }
  // Records the sampled entries at a load, for check_unchanged().
  void sample_parameters() noexcept { sample_into(sampled_); }
  // A write through a span (or a weight() or bias() view) taken before the last load leaves the
  // kept copies of W stale. The two sampled entries catch the usual case, an optimiser's whole
  // step (it moves every entry), for two loads from lines that the forward reads anyway. Returns
  // whether it checked (copies are kept).
  bool check_unchanged() const {
    if (!keeps_copies()) return false;
    std::array<Scalar, 2> now;
    sample_into(now);
    expects(std::memcmp(now.data(), sampled_.data(), sizeof(now)) == 0,
            "Sequential: the parameters changed through a span or view taken before the last forward, so the copies of W "
            "kept since are stale: take parameters(), weight() or bias() again after each forward and backward");
    return true;
  }
  // After a backward (on the calling thread, once its steps are done): with bfloat16 products its
  // input steps packed W^T's pairs where they were not there, so they are now.
  void backward_pairs_made() noexcept { backward_pairs_fresh_ = backward_pairs_fresh_ || products_ == Products::bfloat16; }
  // What the parameters' writers do: every copy of W kept across forwards and backwards is out of date.
  void mark_written() noexcept {
    narrow_columns_fresh_ = false;
    tiled_columns_fresh_ = false;
    forward_pairs_fresh_ = false;
    backward_pairs_fresh_ = false;
    dot_pairs_fresh_ = false;
    lanes_ = LaneCopy::stale;
  }
  // Whether layer l's forward reads the column-major copy, for a batch that is `tiled` or not: the
  // one rule both staging and the forward follow.
  template <std::size_t l>
  static constexpr bool uses_columns(bool tiled) {
    return Kernel<l>::stages_columns && (tiled || Kernel<l>::columns_at_any_batch);
  }
  // Columns of load_pair()'s second batch (0 after load()).
  [[nodiscard]] Index second_batch() const noexcept { return loaded_ > batch_ ? loaded_ - pair_offset(batch_) : 0; }
  // Which rows of a layer's W one stage_layer() call copies: all, or on two threads each half.
  enum class RowHalf { all, first, second };
  // Whether layer l's column-major copy for tiled batches is made half on each thread: a layer
  // whose rows split into halves of whole 16 x 16 blocks. Each thread then reads the rows that its
  // half of an optimiser step (Adam::apply on two halves of the parameters) has just written, in
  // its own core's cache. In a profile of the two-thread update, one thread copying the policy's
  // 256 x 256 W took about 47 us, where a copy on one thread takes about 8 (docs/benchmarks.md,
  // forty-third session). Same copies, bit for bit.
  template <std::size_t l>
  static constexpr bool stage_split() {
    return Kernel<l>::stages_columns && !Kernel<l>::columns_at_any_batch && outs[l] % 32 == 0 && ins[l] % 16 == 0;
  }
  template <std::size_t... I>
  void stage_layers(bool tiled, bool dots, PairRunner* runner, std::index_sequence<I...>) {
    if (runner != nullptr && runner->threads() == 2 && tiled && !staged_bf16_ && !tiled_columns_fresh_ && (stage_split<I>() || ...)) {
      runner->run([&] { (stage_layer<I>(tiled, dots, RowHalf::first), ...); },
                  [&] { (stage_layer<I>(tiled, dots, RowHalf::second), ...); });
      return;
    }
    (stage_layer<I>(tiled, dots, RowHalf::all), ...);
  }
  // Layer l's copies for the loaded batches, those not already there: the column-major float copy,
  // or with bfloat16 products the forward's pairs (`tiled`) and the one-column forward's row-major
  // pairs (`dots`; stage_weights asks only when they are out of date). With `half` first, the
  // stage_split layers' copies get their first half of rows and every other copy is made whole;
  // with second, only the stage_split layers' second halves.
  template <std::size_t l>
  void stage_layer(bool tiled, bool dots, RowHalf half) {
    if constexpr (stage_split<l>()) {
      if (half != RowHalf::all) {  // (stage_layers asks for halves of a tiled float copy that is not fresh)
        const Index rows = outs[l] / 2;
        to_column_major_rows(outs[l], ins[l], params_.data() + offsets[l], w_columns_.data() + column_offsets[l],
                             half == RowHalf::first ? 0 : rows, rows);
        return;
      }
    }
    if (half == RowHalf::second) return;
    if constexpr (Kernel<l>::stages_columns) {  // (to_column_major is float-only: not named for other layers)
      if constexpr (Kernel<l>::takes_bf16) {
        if (staged_bf16_) {  // the forward of a tiled batch takes the pairs, never the float copy
          if (tiled && !forward_pairs_fresh_) Kernel<l>::pack_forward_pairs(params_.data() + offsets[l], w_pairs_.data() + pair_offsets[l]);
          if (dots) Kernel<l>::pack_dot_pairs(params_.data() + offsets[l], dot_pairs_.data() + pair_offsets[l] / 2);
          return;
        }
      }
      // A narrow input layer's copy serves every load (columns_at_any_batch) and its region holds
      // nothing else (at 256 x 17 it takes 0.3-0.5 us, a fifth of act at HalfCheetah's sizes); the
      // other layers' copies serve tiled batches only, in a room they may share with the lane copy.
      if (Kernel<l>::columns_at_any_batch ? narrow_columns_fresh_ : tiled_columns_fresh_) return;
      if (uses_columns<l>(tiled)) to_column_major(outs[l], ins[l], params_.data() + offsets[l], w_columns_.data() + column_offsets[l]);
    }
  }

  // Layer l reads dL/d(its output) from one ping-pong buffer and writes dL/d(its input) into the other.
  template <std::size_t l>
  Scalar* grad_buffer() {
    return (L - 1 - l) % 2 == 0 ? grad_a_.data() : grad_b_.data();
  }
  // Checks at compile time that dL/dy has the network's output rows, naming the mistake, and says
  // whether it has (as require_rows does, for an `if constexpr`).
  template <class DY>
  static consteval bool require_gradient_rows() {
    static_assert(DY::RowsAtCompileTime == out,
                  "SAC_GRADIENT_ROWS_DO_NOT_MATCH_NETWORK_OUTPUT: dy must have the network's output size as rows");
    return DY::RowsAtCompileTime == out;
  }
  template <class DY>
  void start_backward(const MatrixBase<DY>& dy) {
    expects(dy.cols() == batch_, "Sequential::backward: dy must match the batch of the last forward");
    check_unchanged();
    if constexpr (require_gradient_rows<DY>()) batch_map<out>(grad_buffer<L - 1>(), batch_) = dy;
  }
  template <bool Params, bool Input, class DY>
  void backward_impl(const MatrixBase<DY>& dy) {
    start_backward(dy);
    backward_layers<Params, Input>(std::make_index_sequence<L>{});
    backward_pairs_made();
    if constexpr (Input) grad_x_columns_ = batch_;
  }
  // backward_input_columns' layers, top down: the input steps on n gathered columns.
  template <std::size_t... I>
  void input_layers(Index n, const Index* columns, std::index_sequence<I...>) {
    ZeroRowRoom room;
    (backward_input_step<L - 1 - I, true, true>(fill_zero_row_room<L - 1 - I, false>(n, room), n, columns), ...);
  }
  template <bool Params, bool Input, std::size_t... I>
  void backward_layers(std::index_sequence<I...>) {
    (backward_layer<L - 1 - I, Params, Input>(), ...);
  }
  template <std::size_t... I>
  void backward_pipelined(PairRunner& runner, std::index_sequence<I...>) {
    (pipelined_layer<L - 1 - I>(runner), ...);
  }
  template <std::size_t l>
  void pipelined_layer(PairRunner& runner) {
    if constexpr (l > 0) {
      // Each thread fills a room of its own (the same rows), in its own core's cache: one room
      // filled before both steps made this backward slower than the second scan and gather cost,
      // likely as the helper reads rows gathered in the other core's cache (docs/benchmarks.md,
      // forty-second session).
      runner.run([this] {
        ZeroRowRoom room;
        backward_input_step<l, false>(fill_zero_row_room<l, false>(batch_, room));
      }, [this] {
        ZeroRowRoom room;
        backward_weight_step<l>(fill_zero_row_room<l, true>(batch_, room, true));
      });
    } else {
      ZeroRowRoom room;
      backward_weight_step<0>(fill_zero_row_room<0, true>(batch_, room));  // nothing left to overlap with
    }
  }
  template <std::size_t l, bool Params, bool Input>
  void backward_layer() {
    ZeroRowRoom filled;
    const ZeroRowRoom* const room = fill_zero_row_room<l, Params>(batch_, filled);
    if constexpr (Params) backward_weight_step<l>(room);
    backward_input_step<l, Input>(room);
  }
  // dW_l = g_l x_l^T and db_l = sum of g_l's columns (over the rows `room` keeps, when not null).
  template <std::size_t l>
  void backward_weight_step(const ZeroRowRoom* room) {
    ConstBatchMap<outs[l], Scalar> g = output_gradient<l>(batch_);
    if constexpr (Kernel<l>::takes_bf16) {
      if (products_ == Products::bfloat16) {
        Kernel<l>::backward_parameters_bf16(grads_.data() + offsets[l], batch_map<ins[l]>(layer_input<l>(), batch_), g, dw_x_pairs_.data(),
                                            dw_dy_pairs_.data());
        return;
      }
    }
    Kernel<l>::backward_parameters(grads_.data() + offsets[l], batch_map<ins[l]>(layer_input<l>(), batch_), g, room);
  }
  // g_(l-1) = f'(x_l) * W_l^T g_l into the other ping-pong buffer (for l = 0: dL/dx when Input).
  // The gradient buffers hold the batch's columns or, when Gathered, n of them: columns[0..n) in
  // that order (backward_input_columns), whose activations f' is read from. Over the units `room`
  // keeps, when not null.
  template <std::size_t l, bool Input, bool Gathered = false>
  void backward_input_step(const ZeroRowRoom* room, Index n = 0, const Index* columns = nullptr) {
    if constexpr (!Gathered) n = batch_;
    ConstBatchMap<outs[l], Scalar> g = output_gradient<l>(n);
    if constexpr (l > 0) {
      BatchMap<ins[l], Scalar> g_in = batch_map<ins[l]>(grad_buffer<l - 1>(), n);
      const ConstBatchMap<ins[l], Scalar> x = batch_map<ins[l]>(layer_input<l>(), batch_);
      if constexpr (std::is_same_v<Activation, Relu> && Kernel<l>::fuses_relu_backward) {
        // f'(x_l) applied as the product is stored (the same bits as the second pass below)
        if constexpr (Kernel<l>::takes_bf16) {
          if (products_ == Products::bfloat16) {
            std::uint32_t* const w_pairs = w_pairs_.data() + pair_offsets[l] + Kernel<l>::pair_words;
            if (!backward_pairs_fresh_) Kernel<l>::pack_backward_pairs(params_.data() + offsets[l], w_pairs);
            Kernel<l>::backward_input_relu_bf16(g, g_in, x.data(), Gathered ? columns : nullptr, w_pairs, dy_pairs_.data());
            return;
          }
        }
        Kernel<l>::backward_input_relu(params_.data() + offsets[l], g, g_in, x.data(), Gathered ? columns : nullptr, room);
      } else {
        Kernel<l>::backward_input(params_.data() + offsets[l], g, g_in);
        if constexpr (Gathered) {
          for (Index j = 0; j < n; ++j) Activation::backward(g_in.col(j), x.col(columns[j]));
        } else {
          Activation::backward(g_in, x);
        }
      }
    } else if constexpr (Input) {
      Kernel<0>::backward_input(params_.data(), g, batch_map<in>(grad_x_.data(), n));
    }
  }
  template <std::size_t l>
  const Scalar* grad_buffer_c() const {
    return (L - 1 - l) % 2 == 0 ? grad_a_.data() : grad_b_.data();
  }

  AlignedBuffer<Scalar> params_;
  AlignedBuffer<Scalar> grads_;
  AlignedBuffer<Scalar> input_;
  std::array<AlignedBuffer<Scalar>, L> acts_;
  // The backward's ping-pong buffers of dL/d(a layer's output), written before they are read in
  // each backward: scratch, so a copy (a target network's) leaves their pages untouched, as do
  // columns no backward reaches (the policy's, sized for load_pair's two batches).
  ScratchBuffer<Scalar> grad_a_;
  ScratchBuffer<Scalar> grad_b_;
  AlignedBuffer<Scalar> grad_x_;  // (kept by a copy: input_gradient() reads it across calls)
  AlignedBuffer<Scalar> w_columns_;  // column-major (or lane-major) W of the layers whose forward takes it
  // The backward's ZeroRowRoom regions (where any_skips): row sets and the output gradient's kept
  // rows, for the two rooms, and W's kept rows, for the first. Scratch: a copy of the network (a
  // target's) gets room but not the contents, and pages no backward writes stay untouched.
  ScratchBuffer<std::uint64_t> zero_rows_;
  ScratchBuffer<Scalar> zero_row_dy_;
  ScratchBuffer<Scalar> zero_row_w_;
  // Products::bfloat16's workspaces (empty until set_products asks for it): W's pairs per layer
  // (the forward's, then the backward's W^T's), the forward's input columns, the
  // weight gradient's interleaved x and dy columns, the input gradient's dy columns, and W's
  // row-major pairs for a forward of one column. The column workspaces are scratch, as grad_a_.
  AlignedBuffer<std::uint32_t> w_pairs_;
  ScratchBuffer<std::uint32_t> x_pairs_;
  ScratchBuffer<std::uint32_t> dw_x_pairs_;
  ScratchBuffer<std::uint32_t> dw_dy_pairs_;
  ScratchBuffer<std::uint32_t> dy_pairs_;
  AlignedBuffer<std::uint32_t> dot_pairs_;  // W's row-major pairs per layer for one-column forwards, valid while dot_pairs_fresh_
  Products products_ = Products::float32;
  bool dot_pairs_fresh_ = false;  // whether dot_pairs_ holds the parameters' W (cleared by handing them out for writing)
  bool staged_bf16_ = false;  // whether the last load staged the forward's bfloat16 pairs
  bool narrow_columns_fresh_ = false;  // whether the narrow input layers' column-major copies hold the parameters' W
  bool tiled_columns_fresh_ = false;   // whether w_columns_ holds the other layers' column-major W (a tiled batch's)
  bool forward_pairs_fresh_ = false;   // whether w_pairs_ holds the forward's pairs of the parameters' W
  bool backward_pairs_fresh_ = false;  // whether w_pairs_ holds the backward's pairs of the parameters' W^T
  std::array<Scalar, 2> sampled_{};  // sample_parameters() at the last load that made copies
  // What w_columns_ holds for the layers that uses_lanes, for one-column forwards: not their
  // lane-major copy (stale); not yet, after one one-column load since the last write or tiled load
  // (asked_once: a single act after each update, as in training, never pays for the copy); the
  // copy of the parameters as they are (fresh, from the second such load on); or nothing usable,
  // as some W is not finite (not_finite).
  enum class LaneCopy : unsigned char { stale, asked_once, fresh, not_finite };
  LaneCopy lanes_ = LaneCopy::stale;
  Index max_batch_;
  Index batch_ = 0;   // columns of the batch that output() and backward() refer to
  Index loaded_ = 0;  // columns loaded (batch_, or load_pair()'s two batches and the gap between)
  Index grad_x_columns_ = 0;  // columns of dL/dx in grad_x_
};

namespace detail {
template <class Scalar, class Activation, auto dims, class Indices>
struct SequentialFromDims;
template <class Scalar, class Activation, auto dims, std::size_t... I>
struct SequentialFromDims<Scalar, Activation, dims, std::index_sequence<I...>> {
  using type = Sequential<Scalar, Activation, Dense<dims[I], dims[I + 1]>...>;
};
template <int In, int Out, class H, class Scalar, class Activation>
struct MlpFor {
  static_assert(sizeof(H) == 0, "SAC_MLP_HIDDEN_MUST_BE_A_HIDDEN_LIST: write Mlp<In, Out, Hidden<256, 256>>");
};
template <int In, int Out, int... H, class Scalar, class Activation>
struct MlpFor<In, Out, Hidden<H...>, Scalar, Activation> {
  static constexpr std::array<int, sizeof...(H) + 2> dims{In, H..., Out};
  using type = typename SequentialFromDims<Scalar, Activation, dims, std::make_index_sequence<sizeof...(H) + 1>>::type;
};
}  // namespace detail

/// A multilayer perceptron In -> H... -> Out with `Activation` (ReLU by default) after each hidden
/// layer and a linear output, as the tutorial's nn.Sequential networks.
template <int In, int Out, class H = Hidden<256, 256>, class Scalar = float, class Activation = Relu>
using Mlp = typename detail::MlpFor<In, Out, H, Scalar, Activation>::type;

}  // namespace sac::nn
