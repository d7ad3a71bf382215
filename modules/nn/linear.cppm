// A fully connected layer y = W x + b with compile-time sizes. Weights (Out x In, PyTorch's
// [out, in] layout) and bias sit in one flat parameter array [W | b]; the gradients in a second
// array of the same layout. The kernels in LinearKernel serve both the standalone Linear and the
// layers inside an Mlp, whose parameters are one contiguous array for all layers.
module;
#include <Eigen/Core>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <type_traits>

export module sac.nn:linear;

import sac.core;
import :eigen;
import :activation;
import :small_gemm;

export namespace sac::nn {

/// Room for a layer's backward to leave out the rows of dy that are zero in every column (the
/// units a ReLU switched off for the whole batch): those rows add only exact zeros to the products,
/// so the products over the others have the same bits (LinearKernel::backward_parameters and
/// backward_input_relu). Regions of the caller's workspaces, sized for the layer and the batch;
/// LinearKernel::leave_out_zero_rows() fills it from one dy, once for both of the layer's steps.
struct ZeroRowRoom {
  std::uint64_t* rows = nullptr;  ///< row_set_words(Out) words: the rows of dy kept
  float* dy = nullptr;            ///< Out x batch floats: the kept rows of dy, gathered
  float* w = nullptr;             ///< Out x In floats: W's kept rows, gathered (backward_input_relu only)
  const float* source = nullptr;  ///< the dy the room was filled from (by leave_out_zero_rows)
  Index columns = 0;              ///< that dy's columns
  Index kept = 0;                 ///< rows of dy kept: Out when the products take every row
};

/// The maths of one Out x In layer over flat parameter storage [W | b] (no storage of its own).
template <int In, int Out, class Scalar>
struct LinearKernel {
  static_assert(In > 0 && Out > 0, "SAC_LAYER_SIZES_MUST_BE_POSITIVE: Linear<In, Out> needs In > 0 and Out > 0");

  static constexpr int in = In;                               ///< input features
  static constexpr int out = Out;                             ///< output features
  static constexpr std::size_t weight_count = std::size_t{Out} * In;  ///< entries of W
  static constexpr std::size_t parameter_count = weight_count + Out;  ///< entries of W and b

  /// W viewed in a parameter (or gradient) array.
  static WeightMap<In, Out, Scalar> weight(Scalar* p) { return WeightMap<In, Out, Scalar>(p); }
  /// W viewed in a read-only parameter array.
  static ConstWeightMap<In, Out, Scalar> weight(const Scalar* p) { return ConstWeightMap<In, Out, Scalar>(p); }
  /// b viewed in a parameter (or gradient) array.
  static BiasMap<Out, Scalar> bias(Scalar* p) { return BiasMap<Out, Scalar>(p + weight_count); }
  /// b viewed in a read-only parameter array.
  static ConstBiasMap<Out, Scalar> bias(const Scalar* p) { return ConstBiasMap<Out, Scalar>(p + weight_count); }

  /// PyTorch's default nn.Linear initialisation: W and b ~ U(-1/sqrt(In), 1/sqrt(In)), W row by row then b.
  static void initialize(Scalar* p, Rng& rng) {
    const double bound = 1.0 / std::sqrt(static_cast<double>(In));
    for (std::size_t i = 0; i < parameter_count; ++i) {
      p[i] = static_cast<Scalar>(rng.uniform(-bound, bound));
    }
  }

  /// Whether forward() can take W column-major from the caller (`w_columns`) for the tiled
  /// kernel: the output has a multiple of 16 rows (and the build has AVX-512 or AVX2).
  static constexpr bool forward_takes_columns = tiled_gemm_serves<Scalar, Out>();
  /// Whether forward() can take W column-major (`w_columns`) for gemm_few_rows instead of Eigen's
  /// product: a head of 4, 8 or 12 outputs after at least 16 inputs (where Eigen takes its general
  /// product, whose order and bits gemm_few_rows keeps).
  static constexpr bool forward_takes_few_rows = few_rows_gemm_serves<Scalar, Out>() && In >= 16;
  /// Whether forward() computes a head of 2 or 3 outputs after at least 16 inputs (Pendulum's
  /// policy head) by gemm_under_four_rows on W as it is, for two columns or more: Eigen's general
  /// product, bit for bit, without its packing of x.
  static constexpr bool forward_takes_under_four = under_four_rows_gemm_serves<Scalar, Out>() && In >= 16;
  /// Whether forward() reads a column-major copy of W for batches of tiled_batch columns or more.
  static constexpr bool stages_columns = forward_takes_columns || forward_takes_few_rows;
  /// Whether forward() is better served by the tiled kernel on a column-major copy even for a
  /// single column: an input layer whose width is not a multiple of 16 (3, 4, 17, 23 features),
  /// whose copy takes well under a microsecond (34 ns at 256 x 3: permutes in registers up to 8
  /// features, 16 x 16 blocks beyond) and whose row-major product Eigen runs slowly.
  static constexpr bool columns_at_any_batch = forward_takes_columns && !tiled_gemm_serves<Scalar, In>();

  /// Whether forward() can compute a batch of one column as one dot product per row of W as it is
  /// (gemm_dot, eight rows at once): the input has a multiple of 16 features (and the build has
  /// AVX-512 or AVX2). act's single state takes less time this way, whole, than Eigen's product of its
  /// 256 x 256 layer alone, with that product's bits (Eigen's row-major matrix-vector product).
  static constexpr bool forward_takes_dots = tiled_gemm_serves<Scalar, In>();
  /// Whether forward_lanes() is there: float, In and Out multiples of 16 (In at most 1024), a W
  /// too large for L1 (In Out >= 128 x 128: at 64 x 64 the dot products on W as it is take 83 ns,
  /// gemm_lanes 101-114 at any share of zeros; at 128 x 128 and 43% zeros 596 against 364,
  /// nn_bench LaneMatVec; built for AVX2, 97 against 99-114 and 641 against 273) and a build with
  /// AVX-512 or AVX2 (lane_gemv_available).
  static constexpr bool forward_takes_lanes = lane_gemv_available && std::is_same_v<Scalar, float> && In % 16 == 0 &&
                                              Out % 16 == 0 && In <= 1024 && In * Out >= 128 * 128;
  /// Whether forward() computes a one-output layer (a critic's Q head) as one dot product per
  /// column at every batch: gemm_dot with x's columns as its rows and W's one row as its column.
  /// These are the bits of Eigen's matrix-vector product, which Eigen takes for W x from two
  /// columns on, in less time: 140 against 184 ns at 64 inputs and batch 100, 1.76 against 2.41 us
  /// at 256 and 256 (nn_bench QHeadForward).
  static constexpr bool forward_dots_columns = Out == 1 && forward_takes_dots;

  /// y = f(W x + b) for every column, with f an activation (Identity: none). `w_columns` is W
  /// column-major (to_column_major of W, Out x In), or null: with it the tiled kernel computes the
  /// product and applies the bias and a ReLU as each block is stored (or, for a head of 4, 8 or 12
  /// outputs, gemm_few_rows computes Eigen's product, bit for bit); without it W is read as it is:
  /// for a head of 2 or 3 outputs by gemm_under_four_rows (two columns or more), for one output by
  /// gemm_dot, when `dots` (a batch of one column, where forward_takes_dots) by gemm_dot, each in
  /// the bits of Eigen's product, and otherwise by Eigen (the better choice for a few columns, where
  /// the copy would cost more than it saves).
  template <class Activation = Identity>
  static void forward(const Scalar* p, const Scalar* w_columns, ConstBatchMap<In, Scalar> x, BatchMap<Out, Scalar> y,
                      bool dots = false) {
    if constexpr (forward_takes_columns) {
      if (w_columns != nullptr) {
        constexpr bool relu = std::is_same_v<Activation, Relu>;
        gemm_broadcast(Out, w_columns, Out, x.data(), 1, In, In, y.data(), x.cols(), {.bias = p + weight_count, .relu = relu});
        if constexpr (!relu) Activation::forward(y);
        return;
      }
    }
    if constexpr (forward_takes_few_rows) {
      if (w_columns != nullptr) {
        gemm_few_rows(Out, w_columns, x.data(), In, y.data(), x.cols(), eigen_pass_depth(x.cols()));
        add_bias<Activation>(bias(p), y);
        return;
      }
    }
    if constexpr (forward_takes_under_four) {
      if (!dots && x.cols() >= 2) {  // one column: Eigen's matrix-vector product (or gemm_dot), other bits
        gemm_under_four_rows(Out, p, x.data(), In, y.data(), x.cols(), eigen_pass_depth(x.cols()));
        add_bias<Activation>(bias(p), y);
        return;
      }
    }
    if constexpr (forward_dots_columns) {
      gemm_dot(x.cols(), x.data(), p, In, y.data(), 1);  // y(0, j) = x(:, j) . W(0, :), y's columns contiguous
      add_bias<Activation>(bias(p), y);
      return;
    }
    if constexpr (forward_takes_dots) {
      if (dots) {
        gemm_dot(Out, p, x.data(), In, y.data(), x.cols());  // row-major W is gemm_dot's A as it is
        add_bias<Activation>(bias(p), y);
        return;
      }
    }
    y.noalias() = weight(p) * x;
    add_bias<Activation>(bias(p), y);
  }
  /// forward() of one column by dot products (`dots`), bit for bit, with W read through its
  /// lane-major copy `w_lanes` (to_lane_columns of a finite W): gemm_lanes reads only the columns
  /// of W that nonzero inputs multiply (about half of them after a ReLU); then the bias and f, as forward().
  template <class Activation = Identity>
  static void forward_lanes(const Scalar* p, const Scalar* w_lanes, ConstBatchMap<In, Scalar> x, BatchMap<Out, Scalar> y) {
    static_assert(forward_takes_lanes, "forward_lanes needs float, In and Out multiples of 16 (In <= 1024) and AVX-512 or AVX2");
    expects(x.cols() == 1, "LinearKernel::forward_lanes: one column");
    gemm_lanes(Out, w_lanes, p, x.data(), In, y.data());
    add_bias<Activation>(bias(p), y);
  }
  /// y <- f(y + b) column by column: one pass over y while each column sits in L1 (Eigen's
  /// `colwise() = b` broadcast runs scalar). The sum rounds as b + W x did, so the bits are the same.
  template <class Activation = Identity, class Y>
  static void add_bias(ConstBiasMap<Out, Scalar> b, Y&& y) {
    if constexpr (Out == 1) {
      y.array() += b(0);  // one row: add along it (vectorised over the batch)
      Activation::forward(y);
    } else {
      for (Index j = 0; j < y.cols(); ++j) {
        y.col(j) += b;
        Activation::forward(y.col(j));
      }
    }
  }
  /// Whether backward_parameters() and backward_input_relu() can take a ZeroRowRoom: where the
  /// tiled kernel computes the product (In a multiple of 16), whose entries are chains over k in
  /// order, so that leaving out terms that add exact zeros keeps their bits, on AVX-512 or AVX2
  /// (zero_row_skip_available), and W has at least 128 x 128 entries: at hidden 64 gathering the
  /// rows costs about what leaving them out saves.
  static constexpr bool skips_zero_rows = zero_row_skip_available && tiled_gemm_serves<Scalar, In>() && In * Out >= 128 * 128;
  /// The fewest zero rows of dy that the products leave out: an eighth of them. Gathering dy's
  /// other rows and W's, and moving dW's columns into place, costs about what leaving out 10 to 20
  /// rows of 256 saves.
  static constexpr Index fewest_zero_rows = Out / 8;
  /// Fills `room` from dy for this backward's backward_parameters() and backward_input_relu(): the
  /// rows kept are those of units whose row of dy is not zero throughout the batch or whose row of
  /// W is not finite (its terms W(k, i) * 0 are NaN in dx). When at least fewest_zero_rows are left
  /// out, the kept rows of dy are gathered into room.dy and room.kept counts them; else room.kept =
  /// Out and both steps take the full products. One pass for both steps, which may then run at once.
  static void leave_out_zero_rows(const Scalar* p, ConstBatchMap<Out, Scalar> dy, ZeroRowRoom& room) {
    static_assert(skips_zero_rows, "leave_out_zero_rows needs skips_zero_rows (AVX-512 or AVX2, the tiled kernel, W of 128 x 128 or more)");
    const Index n = dy.cols();
    room.source = dy.data();
    room.columns = n;
    room.kept = Out;
    Index kept = nonzero_rows(Out, dy.data(), n, room.rows);
    if (Out - kept < fewest_zero_rows) return;
    for (Index o = 0; o < Out; ++o) {
      if (!in_row_set(room.rows, o) && !all_finite(p + o * Index{In}, In)) {
        room.rows[o / 64] |= std::uint64_t{1} << (o % 64);
        ++kept;
      }
    }
    if (Out - kept < fewest_zero_rows) return;
    gather_rows(Out, dy.data(), n, room.rows, kept, room.dy);
    room.kept = kept;
  }
  /// dW = dy x^T and db = sum over columns of dy (overwriting the gradient array). With `room`
  /// (filled from this dy by leave_out_zero_rows), dW's rows of the units left out are set to +0
  /// and the product runs over the kept rows only, when x is finite: the same bits (a non-finite x
  /// takes the full product, as weight_gradient_of_kept_rows says).
  static void backward_parameters(Scalar* g, ConstBatchMap<In, Scalar> x, ConstBatchMap<Out, Scalar> dy,
                                  const ZeroRowRoom* room = nullptr) {
    if constexpr (tiled_gemm_serves<Scalar, In>()) {
      // dW^T = x dy^T: row-major dW is column-major dW^T (In x Out), A = x, B(j, o) = dy(o, j).
      if (room == nullptr || !leaves_out_rows(*room, dy) || !weight_gradient_of_kept_rows(g, x, *room)) {
        gemm_broadcast(In, x.data(), In, dy.data(), Out, 1, x.cols(), g, Out);
      }
    } else if constexpr (narrow_input) {
      // An input layer of 3, 4, 17 or 23 features: dW column-major (Out x In) = dy x^T with
      // A = dy, B(j, i) = x(i, j), then stored row-major.
      alignas(64) float dw_columns[weight_count];
      gemm_broadcast(Out, dy.data(), Out, x.data(), In, 1, x.cols(), dw_columns, In);
      to_column_major(In, Out, dw_columns, g);  // dW^T (In x Out, row-major) to column-major: dW row-major
    } else {
      // dW is written through a runtime-sized view of the same memory: with a fixed 512 x 512
      // destination, Eigen 3.4's compile-time unrolling cost overflows an int and fails to compile.
      Eigen::Map<Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, weight_order<In>>> dw(g, Out, In);
      dw.noalias() = dy * x.transpose();
    }
    if constexpr (tiled_gemm_serves<Scalar, Out>()) {
      column_sums(Out, dy.data(), dy.cols(), g + weight_count);  // db: Eigen's rowwise().sum(), in one pass over dy
    } else {
      bias(g).noalias() = dy.rowwise().sum();
    }
  }
  /// Whether `room`, filled from dy by leave_out_zero_rows (a contract), leaves rows out.
  static bool leaves_out_rows(const ZeroRowRoom& room, ConstBatchMap<Out, Scalar> dy) {
    expects(room.source == dy.data() && room.columns == dy.cols(), "LinearKernel: the ZeroRowRoom was filled from another dy");
    return room.kept < Out;
  }
  /// Whether backward_input_relu() is there: the tiled kernel computes dx (In a multiple of 16).
  static constexpr bool fuses_relu_backward = tiled_gemm_serves<Scalar, In>();
  /// dx = f'(y) * W^T dy for f = ReLU, with f' read off the layer input's activated values y (In x
  /// n', 64-byte aligned; dx's column j goes by y's column columns[j], or by column j when columns
  /// is null): Relu::backward's bits, applied as the tiled kernel stores dx instead of in a second pass.
  /// With `room` (filled from this dy by leave_out_zero_rows), the product runs over the kept
  /// units only: the same bits, as input_gradient_of_kept_rows says.
  static void backward_input_relu(const Scalar* p, ConstBatchMap<Out, Scalar> dy, BatchMap<In, Scalar> dx, const Scalar* y,
                                  const Index* columns = nullptr, const ZeroRowRoom* room = nullptr) {
    static_assert(fuses_relu_backward, "backward_input_relu needs the tiled kernel (float, In a multiple of 16, AVX-512 or AVX2)");
    if (room != nullptr && leaves_out_rows(*room, dy)) return input_gradient_of_kept_rows(p, dx, y, columns, *room);
    gemm_broadcast(In, p, In, dy.data(), 1, Out, Out, dx.data(), dy.cols(), {.mask = y, .mask_columns = columns});
  }
  /// dx = W^T dy.
  static void backward_input(const Scalar* p, ConstBatchMap<Out, Scalar> dy, BatchMap<In, Scalar> dx) {
    if constexpr (tiled_gemm_serves<Scalar, In>()) {
      // A = W^T (In x Out), column-major: exactly row-major W's storage.
      gemm_broadcast(In, p, In, dy.data(), 1, Out, Out, dx.data(), dy.cols());
    } else if constexpr (narrow_input) {
      // A narrow input layer (the critic's dQ/da): dx(i, j) = W(:, i) . dy(:, j), one dot
      // product each, with W's columns made contiguous first.
      alignas(64) float w_columns[weight_count];
      to_column_major(Out, In, p, w_columns);
      gemm_dot(In, w_columns, dy.data(), Out, dx.data(), dy.cols());
    } else {
      dx.noalias() = weight(p).transpose() * dy;
    }
  }

  /// Whether the layer can take bfloat16 products (Products::bfloat16): float, In and Out
  /// multiples of 16 (the hidden-by-hidden layers) and a build with AVX512-BF16.
  static constexpr bool takes_bf16 = bf16_gemm_available && tiled_gemm_serves<Scalar, In>() && tiled_gemm_serves<Scalar, Out>();
  /// Words of forward_bf16's copy of W (and of backward_input_relu_bf16's): W's Out x In entries, two to a word.
  static constexpr std::size_t pair_words = weight_count / 2;
  /// forward_bf16's copy of W, from W as it is (interleave_bf16_row_major): word (i, p) at
  /// w_pairs[p * Out + i] holds W(i, 2p) and W(i, 2p + 1) in bfloat16, gemm_bf16's A.
  static void pack_forward_pairs(const Scalar* p, std::uint32_t* w_pairs) {
    static_assert(takes_bf16, "pack_forward_pairs: the layer takes no bfloat16 products");
    interleave_bf16_row_major(Out, In, p, w_pairs);
  }
  /// forward() in bfloat16 (the tiled kernel's epilogue as in forward()): y = f(W x + b) with W
  /// from pack_forward_pairs and x's columns rounded into x_pairs (In / 2 words per column).
  template <class Activation = Identity>
  static void forward_bf16(const Scalar* p, const std::uint32_t* w_pairs, ConstBatchMap<In, Scalar> x, std::uint32_t* x_pairs,
                           BatchMap<Out, Scalar> y) {
    static_assert(takes_bf16, "forward_bf16: the layer takes no bfloat16 products");
    constexpr bool relu = std::is_same_v<Activation, Relu>;
    to_bf16_pairs(x.data(), In * x.cols(), x_pairs);  // column j's pairs of k at x_pairs + j In / 2
    gemm_bf16(Out, w_pairs, Out, x_pairs, 1, In / 2, In / 2, y.data(), x.cols(), {.bias = p + weight_count, .relu = relu});
    if constexpr (!relu) Activation::forward(y);
  }
  /// forward_dots_bf16's copy of W: W row-major in pairs (to_bf16_pairs), row i's In / 2 words at
  /// w_pairs + i In / 2, word p holding W(i, 2p) and W(i, 2p + 1): gemm_dot_bf16's A.
  static void pack_dot_pairs(const Scalar* p, std::uint32_t* w_pairs) {
    static_assert(takes_bf16, "pack_dot_pairs: the layer takes no bfloat16 products");
    to_bf16_pairs(p, Index(weight_count), w_pairs);
  }
  /// forward() of a batch of one column in bfloat16 (act's single state): y = f(W x + b) with one
  /// dot product per row (gemm_dot_bf16) of W's pairs from pack_dot_pairs and x rounded into
  /// x_pairs (In / 2 words); the bias and f added afterwards, as forward()'s dot products do.
  template <class Activation = Identity>
  static void forward_dots_bf16(const Scalar* p, const std::uint32_t* w_pairs, ConstBatchMap<In, Scalar> x, std::uint32_t* x_pairs,
                                BatchMap<Out, Scalar> y) {
    static_assert(takes_bf16, "forward_dots_bf16: the layer takes no bfloat16 products");
    expects(x.cols() == 1, "LinearKernel::forward_dots_bf16: one column");
    to_bf16_pairs(x.data(), In, x_pairs);
    gemm_dot_bf16(Out, w_pairs, x_pairs, In / 2, y.data(), 1);
    add_bias<Activation>(bias(p), y);
  }
  /// backward_parameters() in bfloat16: dW^T = x dy^T over pairs of columns (x's and dy's columns
  /// 2q and 2q + 1 interleaved into x_pairs, In words each, and dy_pairs, Out words each; an odd
  /// batch's last pair has a high half of 0); db in float, as backward_parameters() sums it.
  static void backward_parameters_bf16(Scalar* g, ConstBatchMap<In, Scalar> x, ConstBatchMap<Out, Scalar> dy, std::uint32_t* x_pairs,
                                       std::uint32_t* dy_pairs) {
    static_assert(takes_bf16, "backward_parameters_bf16: the layer takes no bfloat16 products");
    const Index n = x.cols(), kp = (n + 1) / 2;
    interleave_bf16_columns(In, n, x.data(), x_pairs);
    interleave_bf16_columns(Out, n, dy.data(), dy_pairs);
    // column-major dW^T (In x Out) is row-major dW; B(q, o) = dy_pairs[q * Out + o]
    gemm_bf16(In, x_pairs, In, dy_pairs, Out, 1, kp, g, Out);
    column_sums(Out, dy.data(), n, g + weight_count);
  }
  /// backward_input_relu_bf16's copy of W^T, from W as it is (interleave_bf16_columns): rows 2q
  /// and 2q + 1 of W interleaved, In words each (row-major W is column-major W^T, In x Out).
  static void pack_backward_pairs(const Scalar* p, std::uint32_t* w_pairs) {
    static_assert(takes_bf16, "pack_backward_pairs: the layer takes no bfloat16 products");
    interleave_bf16_columns(In, Out, p, w_pairs);
  }
  /// backward_input_relu() in bfloat16: dx = f'(y) * W^T dy, with W^T's pairs from
  /// pack_backward_pairs and dy's columns rounded into dy_pairs.
  static void backward_input_relu_bf16(ConstBatchMap<Out, Scalar> dy, BatchMap<In, Scalar> dx, const Scalar* y, const Index* columns,
                                       const std::uint32_t* w_pairs, std::uint32_t* dy_pairs) {
    static_assert(takes_bf16, "backward_input_relu_bf16: the layer takes no bfloat16 products");
    to_bf16_pairs(dy.data(), Out * dy.cols(), dy_pairs);
    gemm_bf16(In, w_pairs, In, dy_pairs, 1, Out / 2, Out / 2, dx.data(), dy.cols(), {.mask = y, .mask_columns = columns});
  }

 private:
  // The depth of the passes over k that Eigen's general product W x of n columns makes (its
  // blocking, computeProductBlockingSizes): the heads that keep Eigen's bits take k in those passes.
  static Index eigen_pass_depth(Index n) {
    Index kc = In, mc = Out, nc = n;
    Eigen::internal::computeProductBlockingSizes<Scalar, Scalar, 1>(kc, mc, nc, Index{1});
    return kc;
  }
  // An input layer whose width is not a multiple of 16 but whose output is, small enough for a
  // copy of W on the stack (at most 32 KB): its products go through the tiled kernels on a copy.
  static constexpr bool narrow_input =
      !tiled_gemm_serves<Scalar, In>() && tiled_gemm_serves<Scalar, Out>() && weight_count <= 8192;
  // backward_parameters()' dW^T = x dy^T over the kept rows of dy (room.dy), for finite x. Each
  // entry of the full product is a chain of fused multiply-adds from +0 over the batch; a zero row
  // of dy makes its column of dW^T a chain of x(i, j) * (+-0) terms, +0 for finite x, and leaves
  // the other columns' chains as they are. So the product runs on the kept rows gathered, into
  // dW^T's first columns, which then move to their own columns, right to left (column t goes to
  // o >= t, past every column not yet moved), the others set to +0.
  // Whether x is finite is read off the product, not off x: an infinite or NaN x(i, j) puts a
  // term dy(o, j) x(i, j), infinite or NaN (0 x inf is NaN, in a fused multiply-add too), into
  // the chain of dW(o, i) for every kept unit o, and a chain that meets one never becomes finite
  // again. So x is finite if the first kept unit's row of dW is, a check of In entries instead of
  // x's In x batch. (A finite x whose sums overflow fails the check as well, and takes the full
  // product, the same bits.) With every row left out there is no such row and x itself is read.
  // Returns false, writing nothing that the full product will not overwrite, when x is not finite.
  [[nodiscard]] static bool weight_gradient_of_kept_rows(Scalar* g, ConstBatchMap<In, Scalar> x, const ZeroRowRoom& room) {
    if (room.kept == 0) {
      if (!all_finite(x.data(), Index{In} * x.cols())) return false;
    } else {
      gemm_broadcast(In, x.data(), In, room.dy, room.kept, 1, x.cols(), g, room.kept);
      if (!all_finite(g, In)) return false;
    }
    Index t = room.kept;  // kept rows not yet placed
    for (Index o = Out - 1; o >= 0; --o) {
      Scalar* column = g + o * Index{In};
      if (in_row_set(room.rows, o)) {
        if (--t != o) std::memcpy(column, g + t * Index{In}, sizeof(Scalar) * In);
      } else {
        std::fill_n(column, In, Scalar{0});
      }
    }
    return true;
  }
  // backward_input_relu()'s dx = W^T dy over k, the kept units (room.dy's rows, whose rows of W
  // it gathers into room.w). Each entry of the full product is a chain of fused multiply-adds over
  // k in order; a left-out unit's terms are W(k, i) * (+-0) = +-0 for its finite W, which leave
  // the chain's sum as it is (from +0 it is never -0), so the chain over the kept units, in the
  // same order, has the same bits.
  static void input_gradient_of_kept_rows(const Scalar* p, BatchMap<In, Scalar> dx, const Scalar* y, const Index* columns,
                                          const ZeroRowRoom& room) {
    expects(room.w != nullptr, "LinearKernel::backward_input_relu: the ZeroRowRoom has no room for W's kept rows");
    Index t = 0;
    for (Index o = 0; o < Out; ++o) {  // A = W^T's kept columns: W's kept rows, in order
      if (in_row_set(room.rows, o)) std::memcpy(room.w + (t++) * Index{In}, p + o * Index{In}, sizeof(Scalar) * In);
    }
    gemm_broadcast(In, room.w, In, room.dy, 1, room.kept, room.kept, dx.data(), room.columns, {.mask = y, .mask_columns = columns});
  }
};

/// Checks at compile time that a batch expression has `Rows` rows, naming the mistake, and says
/// whether it has: code that would give the compiler's own errors for a mismatch goes under
/// `if constexpr (require_rows<...>())`, so that the message above is the only one.
template <int Rows, class Derived>
consteval bool require_rows() {
  static_assert(Derived::RowsAtCompileTime == Rows,
                "SAC_BATCH_ROWS_DO_NOT_MATCH_LAYER_INPUT: the batch must have the layer's input size as its "
                "compile-time row count (features are rows, samples are columns)");
  return Derived::RowsAtCompileTime == Rows;
}

/// A standalone fully connected layer with its own parameters, gradients and no workspace: the
/// caller passes the input, output and gradient batches.
template <int In, int Out, class Scalar = float>
class Linear {
 public:
  using Kernel = LinearKernel<In, Out, Scalar>;  ///< the maths
  static constexpr int in = In;                  ///< input features
  static constexpr int out = Out;                ///< output features
  static constexpr std::size_t parameter_count = Kernel::parameter_count;  ///< entries of W and b

  /// A layer initialised as PyTorch does, from `rng`.
  explicit Linear(Rng& rng) : params_(parameter_count), grads_(parameter_count) {
    Kernel::initialize(params_.data(), rng);
  }

  /// W (Out x In).
  [[nodiscard]] WeightMap<In, Out, Scalar> weight() { return Kernel::weight(params_.data()); }
  /// W (Out x In).
  [[nodiscard]] ConstWeightMap<In, Out, Scalar> weight() const { return Kernel::weight(params_.data()); }
  /// b (Out).
  [[nodiscard]] BiasMap<Out, Scalar> bias() { return Kernel::bias(params_.data()); }
  /// b (Out).
  [[nodiscard]] ConstBiasMap<Out, Scalar> bias() const { return Kernel::bias(params_.data()); }
  /// dL/dW from the last backward.
  [[nodiscard]] ConstWeightMap<In, Out, Scalar> weight_grad() const { return Kernel::weight(grads_.data()); }
  /// dL/db from the last backward.
  [[nodiscard]] ConstBiasMap<Out, Scalar> bias_grad() const { return Kernel::bias(grads_.data()); }
  /// All parameters, flat: W row by row, then b.
  [[nodiscard]] std::span<Scalar> parameters() { return params_.span(); }
  /// All parameters, flat: W row by row, then b.
  [[nodiscard]] std::span<const Scalar> parameters() const { return params_.span(); }
  /// All gradients, in the layout of parameters().
  [[nodiscard]] std::span<const Scalar> gradients() const { return grads_.span(); }

  /// y = W x + b; x is In x B, y is Out x B (any B).
  template <class X, class Y>
  void forward(const Eigen::MatrixBase<X>& x, const Eigen::MatrixBase<Y>& y) const {
    static_assert(Y::RowsAtCompileTime == Out, "SAC_OUTPUT_ROWS_DO_NOT_MATCH_LAYER_OUTPUT: the output batch must have Out rows");
    if constexpr (require_rows<In, X>() && Y::RowsAtCompileTime == Out) {  // (else the checks are the only errors)
      auto& out = const_cast<Eigen::MatrixBase<Y>&>(y);  // Eigen's idiom for output parameters
      expects(out.cols() == x.cols(), "Linear::forward: input and output batches differ in size");
      out.noalias() = weight() * x;
      Kernel::add_bias(bias(), out);
    }
  }
  /// Given x and dL/dy, stores dL/dW and dL/db and writes dL/dx = W^T dy.
  template <class X, class DY, class DX>
  void backward(const Eigen::MatrixBase<X>& x, const Eigen::MatrixBase<DY>& dy, const Eigen::MatrixBase<DX>& dx) {
    backward_parameters(x, dy);
    backward_input(dy, dx);
  }
  /// Given x and dL/dy, stores dL/dW and dL/db only.
  template <class X, class DY>
  void backward_parameters(const Eigen::MatrixBase<X>& x, const Eigen::MatrixBase<DY>& dy) {
    static_assert(DY::RowsAtCompileTime == Out, "SAC_GRADIENT_ROWS_DO_NOT_MATCH_LAYER_OUTPUT: dy must have Out rows");
    if constexpr (require_rows<In, X>() && DY::RowsAtCompileTime == Out) {
      expects(x.cols() == dy.cols(), "Linear::backward: x and dy differ in batch size");
      Eigen::Map<Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, weight_order<In>>> dw(grads_.data(), Out, In);  // see LinearKernel
      dw.noalias() = dy * x.transpose();
      Kernel::bias(grads_.data()).noalias() = dy.rowwise().sum();
    }
  }
  /// Writes dL/dx = W^T dy only: the parameters' gradients are left untouched.
  template <class DY, class DX>
  void backward_input(const Eigen::MatrixBase<DY>& dy, const Eigen::MatrixBase<DX>& dx) const {
    static_assert(DY::RowsAtCompileTime == Out, "SAC_GRADIENT_ROWS_DO_NOT_MATCH_LAYER_OUTPUT: dy must have Out rows");
    static_assert(DX::RowsAtCompileTime == In, "SAC_GRADIENT_ROWS_DO_NOT_MATCH_LAYER_INPUT: dx must have In rows");
    if constexpr (DY::RowsAtCompileTime == Out && DX::RowsAtCompileTime == In) {
      auto& out = const_cast<Eigen::MatrixBase<DX>&>(dx);
      expects(out.cols() == dy.cols(), "Linear::backward_input: dy and dx differ in batch size");
      out.noalias() = weight().transpose() * dy;
    }
  }

 private:
  AlignedBuffer<Scalar> params_;
  AlignedBuffer<Scalar> grads_;
};

}  // namespace sac::nn
