// The Eigen types of the network layer: a batch is a matrix with a compile-time row count (the
// feature size) and a runtime column count (the batch size, the only runtime size).
module;
#include <Eigen/Core>

export module sac.nn:eigen;

export namespace sac::nn {

/// Eigen's index type.
using Index = Eigen::Index;
/// Marks a runtime size in Eigen types (Eigen::Dynamic; exported under our name, as Eigen's own
/// constant has internal linkage).
inline constexpr int dynamic = Eigen::Dynamic;

/// An owning batch: Rows features by a runtime number of columns (samples), column-major.
template <int Rows, class Scalar = float>
using Batch = Eigen::Matrix<Scalar, Rows, Eigen::Dynamic>;
/// A writable view of a batch held elsewhere (a workspace), 64-byte aligned at its start.
template <int Rows, class Scalar = float>
using BatchMap = Eigen::Map<Eigen::Matrix<Scalar, Rows, Eigen::Dynamic>, Eigen::AlignedMax>;
/// A read-only view of a batch held elsewhere, 64-byte aligned at its start.
template <int Rows, class Scalar = float>
using ConstBatchMap = Eigen::Map<const Eigen::Matrix<Scalar, Rows, Eigen::Dynamic>, Eigen::AlignedMax>;
/// A fixed-size column vector (observations, actions).
template <int Rows, class Scalar = float>
using Vector = Eigen::Matrix<Scalar, Rows, 1>;
/// Any Eigen matrix or matrix expression, as a function template's parameter type (deduces Derived).
template <class Derived>
using MatrixBase = Eigen::MatrixBase<Derived>;
/// A writable element-wise (Eigen::Array) view of a batch held elsewhere: Rows by a runtime count.
template <int Rows, class Scalar = float>
using ArrayMap = Eigen::Map<Eigen::Array<Scalar, Rows, Eigen::Dynamic>>;
/// A read-only element-wise view of a batch held elsewhere.
template <int Rows, class Scalar = float>
using ConstArrayMap = Eigen::Map<const Eigen::Array<Scalar, Rows, Eigen::Dynamic>>;

/// Storage order of an Out x In weight matrix: row-major like PyTorch's [out, in] tensor, except
/// for a single input, where Eigen requires a column vector to be column-major (same bytes).
template <int In>
inline constexpr int weight_order = In == 1 ? Eigen::ColMajor : Eigen::RowMajor;
/// A writable view of an Out x In weight matrix (PyTorch's layout).
template <int In, int Out, class Scalar>
using WeightMap = Eigen::Map<Eigen::Matrix<Scalar, Out, In, weight_order<In>>, Eigen::Unaligned>;
/// A read-only view of an Out x In weight matrix (PyTorch's layout).
template <int In, int Out, class Scalar>
using ConstWeightMap = Eigen::Map<const Eigen::Matrix<Scalar, Out, In, weight_order<In>>, Eigen::Unaligned>;
/// A writable view of a bias vector.
template <int Out, class Scalar>
using BiasMap = Eigen::Map<Eigen::Matrix<Scalar, Out, 1>, Eigen::Unaligned>;
/// A read-only view of a bias vector.
template <int Out, class Scalar>
using ConstBiasMap = Eigen::Map<const Eigen::Matrix<Scalar, Out, 1>, Eigen::Unaligned>;

/// A view of the first `cols` columns of a workspace buffer of at least rows x cols elements.
template <int Rows, class Scalar>
[[nodiscard]] BatchMap<Rows, Scalar> batch_map(Scalar* data, Index cols) {
  return BatchMap<Rows, Scalar>(data, Rows, cols);
}
/// A read-only view of the first `cols` columns of a workspace buffer.
template <int Rows, class Scalar>
[[nodiscard]] ConstBatchMap<Rows, Scalar> batch_map(const Scalar* data, Index cols) {
  return ConstBatchMap<Rows, Scalar>(data, Rows, cols);
}

}  // namespace sac::nn
