// Register-tiled float products for the networks' layers, without packing on AVX-512. First written for
// hidden 64, where Eigen's general GEMM spent about a third of the update on overhead: packing
// operands into blocks, zeroing the destination, and a slower path for the last 16 of 64 rows
// (profile in docs/benchmarks.md). It also beats Eigen on the 256 x 256 products (210-217 against
// 177-194 GFLOP/s, `nn_bench` TiledGemm and EigenGemm rows): A is read in place, its 16-float
// columns stream from L2 fast enough, and the multiply-adds run at 90-96% of the core's FMA peak.
// C(:, j..j+NR) = sum_k A(:, k) B(k, j..j+NR), with A's columns loaded as 16-float vectors, B's
// entries broadcast, and the M x NR block of C accumulated in registers by one fused multiply-add
// per vector and entry, k in increasing order (in passes of at most 256 k, the sums carried over
// in C). Each entry of C is therefore the same chain of multiply-adds, with the same bits, whatever
// the number of columns and however a caller splits them. Outputs with fewer than 16 rows (the
// critic's dQ/da) and single columns (act's one state) use gemm_dot instead: one dot product per entry.
// The same kernels run on AVX2 with FMA (8-float vectors, 16 registers: blocks of 16 rows by 6
// columns, B packed first unless it fits in L1). gemm_broadcast and column_sums give the same
// bits there, as no entry's chain depends on the vector width; gemm_dot sums in the build's
// lanes, as Eigen's product does.
// gemm_bf16 runs the same tiling on words of two bfloat16 values (vdpbf16ps, AVX512-BF16: two
// multiply-adds per float lane, so twice the rate) for Products::bfloat16, and gemm_dot_bf16 the
// dot products of a single column on them.
module;
#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <utility>
// The float vectors the tiled kernels run on: 16 lanes with AVX-512F, else 8 with AVX2 and FMA
// (Zen 3, Haswell to Alder Lake); with neither, every product uses Eigen.
#if defined(__AVX512F__)
#define SAC_SIMD_AVX512 1
#elif defined(__AVX2__) && defined(__FMA__)
#define SAC_SIMD_AVX2 1
#endif
#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
#include <immintrin.h>
#endif

export module sac.nn:small_gemm;

import sac.core;
import :eigen;

export namespace sac::nn {

/// What gemm_broadcast does to each entry of C before storing it: nothing, + bias(i), or
/// max(+ bias(i), 0), then optionally the ReLU derivative's mask. The sum is rounded first, then
/// the bias added, so the bits are those of adding the bias (and applying ReLU, and the mask) afterwards.
struct GemmEpilogue {
  const float* bias = nullptr;  ///< m entries added to C's rows, or none
  bool relu = false;            ///< then C <- max(C, 0) as Eigen's cwiseMax(0) does (keeps -0 and NaN)
  /// Then C(i, j) <- Y(i, j') > 0 ? C(i, j) : 0 (Relu::backward's select; a NaN in Y gives 0), with
  /// Y m x n' column-major (leading dimension m, the layer's activated output) and j' = j, or
  /// j' = mask_columns[j] when given; none when null.
  const float* mask = nullptr;
  const Index* mask_columns = nullptr;  ///< the column of Y that each column of C is masked by, or null (the same)
};

/// True where the register-tiled kernels (gemm_broadcast, gemm_dot, column_sums and the fast
/// paths of to_column_major) are built: AVX-512F, or AVX2 with FMA. Elsewhere every product uses Eigen.
#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
inline constexpr bool small_gemm_available = true;
#else
inline constexpr bool small_gemm_available = false;
#endif

/// The float lanes of the build's vectors: 16 with AVX-512F, 8 with AVX2 (Eigen's packet size on
/// the same build), 1 otherwise. gemm_dot sums in that many lanes, as Eigen's matrix-vector product does.
#if defined(SAC_SIMD_AVX512)
inline constexpr int simd_lanes = 16;
#elif defined(SAC_SIMD_AVX2)
inline constexpr int simd_lanes = 8;
#else
inline constexpr int simd_lanes = 1;
#endif

/// True where gemm_few_rows and gemm_under_four_rows are built (AVX-512F): they keep the bits of
/// Eigen's general product on an AVX-512 build, whose order an AVX2 build's Eigen does not share.
#if defined(SAC_SIMD_AVX512)
inline constexpr bool head_gemm_available = true;
#else
inline constexpr bool head_gemm_available = false;
#endif

/// True where gemm_lanes and to_lane_columns are built (AVX-512F, or AVX2 with FMA): one column's
/// product that reads only the columns of A its nonzero inputs multiply, in gemm_dot's bits.
#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
inline constexpr bool lane_gemv_available = true;
#else
inline constexpr bool lane_gemv_available = false;
#endif

/// True where the layers' backward leaves out the rows of dy that are zero in every column
/// (LinearKernel::skips_zero_rows): the tiled builds, AVX-512F and AVX2 with FMA, where
/// nonzero_rows and gather_rows test and gather 16 or 8 rows at a time. (They are correct
/// everywhere; a build without the tiled kernels takes Eigen's full products.)
#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
inline constexpr bool zero_row_skip_available = true;
#else
inline constexpr bool zero_row_skip_available = false;
#endif

/// Whether gemm_broadcast serves a product with M output rows: float, a tiled build and M a
/// multiple of 16. It does so at every size the networks use (hidden 64 to 512, batch 1 to 1024).
/// In `nn_bench`'s TiledGemm/EigenGemm rows it ran at 208-221 GFLOP/s against Eigen's 145-198 on
/// AVX-512 (Zen 5); on AVX2 (Zen 3) at 80-85 against Eigen's 80-91, where its fused epilogues
/// (bias, ReLU, the backward's mask) and unpacked A still make the update faster.
template <class Scalar, int M>
[[nodiscard]] constexpr bool tiled_gemm_serves() {
  return small_gemm_available && std::is_same_v<Scalar, float> && M % 16 == 0;
}

/// Whether gemm_few_rows serves a product with M output rows (in Eigen's bits): float, AVX-512
/// and M 4, 8 or 12, the policy's heads for 2, 4 or 6 actions.
template <class Scalar, int M>
[[nodiscard]] constexpr bool few_rows_gemm_serves() {
  return head_gemm_available && std::is_same_v<Scalar, float> && (M == 4 || M == 8 || M == 12);
}

/// Whether gemm_under_four_rows serves a product with M output rows (in Eigen's bits): float,
/// AVX-512 and M 2 or 3, as Pendulum's policy head (the mean and log-std of one action).
template <class Scalar, int M>
[[nodiscard]] constexpr bool under_four_rows_gemm_serves() {
  return head_gemm_available && std::is_same_v<Scalar, float> && (M == 2 || M == 3);
}

}  // namespace sac::nn

namespace sac::nn::tiled {

#if defined(SAC_SIMD_AVX512)
// The build's float vector and the few operations the kernels take from it, in two versions that
// compute the same thing lane by lane: every entry's chain of operations, and so its bits, is the
// same with either (but for Simd::reduce_add, which sums as Eigen's predux does on that build).
struct Simd {
  using F = __m512;
  static constexpr int width = 16;  // float lanes
  static constexpr int max_mr = 4;  // vectors of rows per register block: 4 x nr accumulators + 4 A + 1 broadcast < 32 zmm
  static inline F zero() { return _mm512_setzero_ps(); }
  static inline F load(const float* p) { return _mm512_loadu_ps(p); }
  static inline void store(float* p, F v) { _mm512_storeu_ps(p, v); }
  static inline F set1(float x) { return _mm512_set1_ps(x); }
  static inline F add(F a, F b) { return _mm512_add_ps(a, b); }
  static inline F fmadd(F a, F b, F c) { return _mm512_fmadd_ps(a, b, c); }  // a b + c, rounded once
  static inline F max(F a, F b) { return _mm512_max_ps(a, b); }              // a > b ? a : b
  // x where y > 0 (a NaN in y counts as not), +0 elsewhere.
  static inline F keep_where_positive(F y, F x) { return _mm512_maskz_mov_ps(_mm512_cmp_ps_mask(y, zero(), _CMP_GT_OQ), x); }
  // Eigen's predux<Packet16f>: halves added, 256 bits, then 128 (lane i + lane i + 4), then i + 2, then 0 + 1.
  static inline float reduce_add(F v) { return _mm512_reduce_add_ps(v); }
};
#elif defined(SAC_SIMD_AVX2)
struct Simd {
  using F = __m256;
  static constexpr int width = 8;
  static constexpr int max_mr = 2;  // 2 x nr accumulators + 2 A + 1 broadcast <= 16 ymm: blocks of 16 rows
  static inline F zero() { return _mm256_setzero_ps(); }
  static inline F load(const float* p) { return _mm256_loadu_ps(p); }
  static inline void store(float* p, F v) { _mm256_storeu_ps(p, v); }
  static inline F set1(float x) { return _mm256_set1_ps(x); }
  static inline F add(F a, F b) { return _mm256_add_ps(a, b); }
  static inline F fmadd(F a, F b, F c) { return _mm256_fmadd_ps(a, b, c); }
  static inline F max(F a, F b) { return _mm256_max_ps(a, b); }
  static inline F keep_where_positive(F y, F x) { return _mm256_and_ps(_mm256_cmp_ps(y, zero(), _CMP_GT_OQ), x); }  // all ones, or +0
  // Eigen's predux<Packet8f>: the 128-bit halves added (lane i + lane i + 4), then i + 2, then 0 + 1.
  static inline float reduce_add(F v) {
    const __m128 h = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
    const __m128 q = _mm_add_ps(h, _mm_movehl_ps(h, h));
    return _mm_cvtss_f32(_mm_add_ss(q, _mm_shuffle_ps(q, q, 1)));
  }
};
#endif

#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
inline constexpr int nr = 6;  // columns per register block (Simd::max_mr vectors of rows by nr columns)

inline constexpr Index kc = 256;  // k per pass: a pass's A (up to 64 rows x 256) and B (256 x n) stay in L2

// One step of the sums over k for the element type T of A and B: for float, acc + a b by one fused
// multiply-add per lane; for std::uint32_t, two k at once, each word a pair of bfloat16 values
// (k even in the low half, k + 1 in the high): acc + a_lo b_lo + a_hi b_hi by vdpbf16ps (AVX512-BF16).
template <class T>
struct Step;
template <>
struct Step<float> {
  using Vector = Simd::F;
  static Vector load(const float* a) { return Simd::load(a); }
  static Vector broadcast(float b) { return Simd::set1(b); }
  static Simd::F madd(Simd::F acc, Vector a, Vector b) { return Simd::fmadd(a, b, acc); }
};
#if defined(__AVX512BF16__)
template <>
struct Step<std::uint32_t> {
  using Vector = __m512bh;
  static Vector load(const std::uint32_t* a) { return Vector(_mm512_loadu_si512(a)); }
  static Vector broadcast(std::uint32_t b) { return Vector(_mm512_set1_epi32(int(b))); }
  static __m512 madd(__m512 acc, Vector a, Vector b) { return _mm512_dpbf16_ps(acc, a, b); }
};
#endif

// C(r0 .. r0 + w MR, 0 .. NR) = A(r0.., :) B(:, 0 .. NR) for w = Simd::width, overwriting C (leading dimension ldc),
// or C += A B when `accumulate`: the sums of an earlier pass over smaller k continue in registers,
// so splitting k into passes leaves every entry's chain of fused multiply-adds, and its bits, as it was.
// Always inlined into row_panel: called out of line (as clang chose once the mask epilogue made it
// longer), each call passes the epilogue through memory: the hidden-64 update read 5-10% slower.
template <class T, int MR, int NR>
[[gnu::always_inline]] inline void block(const T* a, Index lda, const T* b, Index bk, Index bn, Index k, float* c,
                                         Index ldc, bool accumulate, GemmEpilogue epilogue) {
  constexpr int w = Simd::width;  // rows per vector (16 words of bfloat16 pairs too, on AVX-512)
  Simd::F acc[MR][NR];
  for (int r = 0; r < MR; ++r) {
    for (int j = 0; j < NR; ++j) acc[r][j] = accumulate ? Simd::load(c + j * ldc + w * r) : Simd::zero();
  }
  for (Index kk = 0; kk < k; ++kk) {
    typename Step<T>::Vector av[MR];
    for (int r = 0; r < MR; ++r) av[r] = Step<T>::load(a + kk * lda + w * r);
    for (int j = 0; j < NR; ++j) {
      const typename Step<T>::Vector bv = Step<T>::broadcast(b[kk * bk + j * bn]);
      for (int r = 0; r < MR; ++r) acc[r][j] = Step<T>::madd(acc[r][j], av[r], bv);
    }
  }
  if (epilogue.bias != nullptr) {
    for (int r = 0; r < MR; ++r) {
      const Simd::F bias = Simd::load(epilogue.bias + w * r);
      for (int j = 0; j < NR; ++j) acc[r][j] = Simd::add(acc[r][j], bias);
    }
  }
  if (epilogue.relu) {
    const Simd::F zero = Simd::zero();
    for (int r = 0; r < MR; ++r) {
      for (int j = 0; j < NR; ++j) acc[r][j] = Simd::max(zero, acc[r][j]);  // 0 > x ? 0 : x
    }
  }
  if (epilogue.mask != nullptr) {  // (rows and columns already offset to this block's)
    for (int j = 0; j < NR; ++j) {
      const float* y = epilogue.mask + (epilogue.mask_columns != nullptr ? epilogue.mask_columns[j] : Index{j}) * ldc;
      for (int r = 0; r < MR; ++r) acc[r][j] = Simd::keep_where_positive(Simd::load(y + w * r), acc[r][j]);
    }
  }
  for (int j = 0; j < NR; ++j) {
    for (int r = 0; r < MR; ++r) Simd::store(c + j * ldc + w * r, acc[r][j]);
  }
}

// The epilogue of the columns from j on: the mask read from column j (or mask_columns[j]) on.
inline GemmEpilogue at_column(const GemmEpilogue& e, Index j, Index ldc) {
  GemmEpilogue at = e;
  if (e.mask_columns != nullptr) {
    at.mask_columns = e.mask_columns + j;
  } else if (e.mask != nullptr) {
    at.mask = e.mask + j * ldc;
  }
  return at;
}

// Rows r0 .. r0 + Simd::width MR of C for every column: full blocks of nr columns, then one narrower block.
template <class T, int MR>
inline void row_panel(const T* a, Index lda, const T* b, Index bk, Index bn, Index k, float* c, Index ldc,
                      Index n, bool acc, GemmEpilogue e) {
  const auto from = [&e, ldc](Index j) { return at_column(e, j, ldc); };
  Index j = 0;
  for (; j + nr <= n; j += nr) block<T, MR, nr>(a, lda, b + j * bn, bk, bn, k, c + j * ldc, ldc, acc, from(j));
  const T* bj = b + j * bn;
  float* cj = c + j * ldc;
  e = from(j);
  switch (n - j) {
    case 5: block<T, MR, 5>(a, lda, bj, bk, bn, k, cj, ldc, acc, e); break;
    case 4: block<T, MR, 4>(a, lda, bj, bk, bn, k, cj, ldc, acc, e); break;
    case 3: block<T, MR, 3>(a, lda, bj, bk, bn, k, cj, ldc, acc, e); break;
    case 2: block<T, MR, 2>(a, lda, bj, bk, bn, k, cj, ldc, acc, e); break;
    case 1: block<T, MR, 1>(a, lda, bj, bk, bn, k, cj, ldc, acc, e); break;
    default: break;
  }
}

#if defined(SAC_SIMD_AVX2)
// On AVX2 the float product reads B packed (Eigen packs it too): read in place, its six columns'
// addresses took a chain of dependent adds per k, and B transposed (the weight gradient's dy)
// took a new cache line per k: the 16 x 6 block ran at 53-80% of the FMA peak, 81-85% packed.
// Packing changes where B's entries are read from, not the sums: the bits stay the same.
inline constexpr Index packed_columns = 16 * nr;  // B's columns per packed chunk: kc x 96 floats, 96 KB
// A pass's B of at most this many floats (32 KB, Zen 3's L1: hidden 64's products at batch 100)
// is read in place: from L1 its reads cost the block little, and packing it took 6% of the
// hidden-64 update (`sac_bench` Update/pendulum/h64/b100 in place against packed, 16 alternated
// runs: fastest 8-10% faster, median 1-7%).
inline constexpr Index packed_above = 8192;

// The 8 x 8 block of floats in r transposed in registers: afterwards lane j of r[i] is lane i of
// r[j] before. Pairs of rows interleaved, then pairs of pairs, then 128-bit halves exchanged.
inline void transpose8_registers(__m256 (&r)[8]) {
  __m256 t[8];
  for (int i = 0; i < 4; ++i) {  // t[2i] = r0 s0 r1 s1 | r4 s4 r5 s5 for rows r, s = 2i, 2i + 1; t[2i + 1] the rest
    t[2 * i] = _mm256_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm256_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  __m256 u[8];
  for (int h = 0; h < 2; ++h) {  // rows 4h .. 4h + 3: u[4h + c] holds column c (and c + 4) of those four rows
    u[4 * h] = _mm256_shuffle_ps(t[4 * h], t[4 * h + 2], 0x44);
    u[4 * h + 1] = _mm256_shuffle_ps(t[4 * h], t[4 * h + 2], 0xee);
    u[4 * h + 2] = _mm256_shuffle_ps(t[4 * h + 1], t[4 * h + 3], 0x44);
    u[4 * h + 3] = _mm256_shuffle_ps(t[4 * h + 1], t[4 * h + 3], 0xee);
  }
  for (int c = 0; c < 4; ++c) {  // columns c and c + 4: the low and the high halves of both groups of rows
    r[c] = _mm256_permute2f128_ps(u[c], u[4 + c], 0x20);
    r[c + 4] = _mm256_permute2f128_ps(u[c], u[4 + c], 0x31);
  }
}

// One block of W columns of B for pack_b: its kb rows of W entries, row kk at o + kk W.
template <int W>
inline void pack_block(const float* b, Index bk, Index bn, Index kb, float* o) {
  Index kk = 0;
  if (bn == 1) {  // B's rows contiguous (B transposed: the weight gradient's dy): each row's W entries as they lie
    for (; kk < kb; ++kk) std::copy_n(b + kk * bk, W, o + kk * W);
  } else if (bk == 1) {  // B's columns contiguous: 8 k of the W columns at a time, transposed in registers
    for (; kk + 8 <= kb; kk += 8) {
      __m256 r[8];
      for (int c = 0; c < 8; ++c) r[c] = c < W ? _mm256_loadu_ps(b + kk + c * bn) : _mm256_setzero_ps();
      transpose8_registers(r);
      // 8 floats per row of W: lanes W .. 7 run into the next row's place, which its own store
      // rewrites, or past the block (the next block's place, or pack_slack past the buffer's end)
      for (int t = 0; t < 8; ++t) _mm256_storeu_ps(o + (kk + t) * W, r[t]);
    }
  }
  for (; kk < kb; ++kk) {
    for (int jj = 0; jj < W; ++jj) o[kk * W + jj] = b[kk * bk + jj * bn];
  }
}
inline constexpr Index pack_slack = 8;  // floats a packed buffer needs past kb nb: pack_block's last store

// f(j, std::integral_constant<int, W>{}) for each block of n columns from j on, W wide: blocks
// of nr, then one of the last n % nr (the blocks pack_b lays out and row_panel_packed reads).
template <class F>
[[gnu::always_inline]] inline void over_blocks(Index n, F&& f) {
  Index j = 0;
  for (; j + nr <= n; j += nr) f(j, std::integral_constant<int, nr>{});
  switch (n - j) {
    case 5: f(j, std::integral_constant<int, 5>{}); break;
    case 4: f(j, std::integral_constant<int, 4>{}); break;
    case 3: f(j, std::integral_constant<int, 3>{}); break;
    case 2: f(j, std::integral_constant<int, 2>{}); break;
    case 1: f(j, std::integral_constant<int, 1>{}); break;
    default: break;
  }
}

// B(kk, j) for kk < kb and j < nb packed block by block: the block of columns j .. j + w (w = nr,
// or fewer for the last) holds its kb rows of w entries, row kk at out + j kb + kk w. out holds
// kb nb + pack_slack floats.
inline void pack_b(const float* b, Index bk, Index bn, Index kb, Index nb, float* out) {
  over_blocks(nb, [&](Index j, auto w) { pack_block<decltype(w)::value>(b + j * bn, bk, bn, kb, out + j * kb); });
}

// row_panel on B packed by pack_b: each block's B read at fixed offsets from one pointer (its
// row stride, the block's width, a constant).
template <int MR>
inline void row_panel_packed(const float* a, Index lda, const float* packed, Index kb, float* c, Index ldc, Index nb,
                             bool acc, const GemmEpilogue& e) {
  over_blocks(nb, [&](Index j, auto w) {
    constexpr int W = decltype(w)::value;
    block<float, MR, W>(a, lda, packed + j * kb, W, 1, kb, c + j * ldc, ldc, acc, at_column(e, j, ldc));
  });
}
#endif

// c[0 .. R) = A(:, i0 .. i0 + R)^T b for one column b: R dot products side by side, so that R
// rows of A stream from L2 at once. Each entry is its own chain, Eigen 3.4's row-major
// matrix-vector product's on the same build (general_matrix_vector_product<RowMajor> for k a
// multiple of the lanes w = Simd::width): w lane sums by fused multiply-adds over k in order from
// +0, Simd::reduce_add (Eigen's predux tree), then added to +0 (Eigen's zeroed destination); so its
// bits depend on neither R nor KV. KV > 0: k = w KV, with b's KV vectors already in registers
// (`bv`); KV = 0: any k, b read as it goes. (At hidden 256 the whole of act now takes less time
// than Eigen's product of its 256 x 256 layer alone: 2.2-2.3 against 2.6-2.8 us in one run of
// sac_bench on AVX-512.)
template <int R, int KV>
inline void dot_rows(const float* a, const float* b, const Simd::F* bv, Index k_given, float* c) {
  constexpr int w = Simd::width;
  // With KV > 0 the row stride is a constant, so that the R rows' loads take fixed displacements
  // from one base register: with k read at run time act's 256 x 256 layer runs 20% slower.
  const Index k = KV > 0 ? Index{w * KV} : k_given;
  Simd::F acc[R];
  const Simd::F b0 = KV > 0 ? bv[0] : Simd::load(b), zero = Simd::zero();
  // From +0, as Eigen's accumulators: fma(a, b, +0) is a product of -0 made +0 (a plain product keeps -0).
  for (int r = 0; r < R; ++r) acc[r] = Simd::fmadd(Simd::load(a + r * k), b0, zero);
  if constexpr (KV > 0) {
    for (int v = 1; v < KV; ++v) {
      for (int r = 0; r < R; ++r) acc[r] = Simd::fmadd(Simd::load(a + r * k + w * v), bv[v], acc[r]);
    }
  } else {
    for (Index kk = w; kk < k; kk += w) {
      const Simd::F bk = Simd::load(b + kk);
      for (int r = 0; r < R; ++r) acc[r] = Simd::fmadd(Simd::load(a + r * k + kk), bk, acc[r]);
    }
  }
  for (int r = 0; r < R; ++r) c[r] = 0.0f + Simd::reduce_add(acc[r]);  // Eigen's res += sum on a zeroed res
}

// One column of gemm_dot: rows eight at a time, then the last 1 to 7.
template <int KV>
inline void dot_column(Index m, const float* a, const float* b, Index k_given, float* c) {
  const Index k = KV > 0 ? Index{Simd::width * KV} : k_given;  // a constant stride, as in dot_rows
  Simd::F bv[KV > 0 ? KV : 1];
  for (int v = 0; v < KV; ++v) bv[v] = Simd::load(b + Simd::width * v);
  Index i = 0;
  for (; i + 8 <= m; i += 8) dot_rows<8, KV>(a + i * k, b, bv, k, c + i);
  switch (m - i) {
    case 7: dot_rows<7, KV>(a + i * k, b, bv, k, c + i); break;
    case 6: dot_rows<6, KV>(a + i * k, b, bv, k, c + i); break;
    case 5: dot_rows<5, KV>(a + i * k, b, bv, k, c + i); break;
    case 4: dot_rows<4, KV>(a + i * k, b, bv, k, c + i); break;
    case 3: dot_rows<3, KV>(a + i * k, b, bv, k, c + i); break;
    case 2: dot_rows<2, KV>(a + i * k, b, bv, k, c + i); break;
    case 1: dot_rows<1, KV>(a + i * k, b, bv, k, c + i); break;
    default: break;
  }
}

#if defined(__AVX512BF16__)
// c[0 .. R) for gemm_dot_bf16: R rows of A's pairs (row r's kp words at a + r kp) against one
// column b of pairs, side by side. Each entry is its own chain: 16 lane sums from +0, lane l over
// words l, l + 16, ... by vdpbf16ps in that order (a masked last vector when kp is not a multiple
// of 16: its missing words count as pairs of zeros), then _mm512_reduce_add_ps; so its bits depend
// on neither R nor KV. KV > 0: kp = 16 KV, with b's KV vectors already in registers (`bv`), and a
// constant row stride (as dot_rows); KV = 0: any kp, b read as it goes.
template <int R, int KV>
inline void dot_rows_bf16(const std::uint32_t* a, const std::uint32_t* b, const __m512bh* bv, Index kp_given, float* c) {
  const Index kp = KV > 0 ? Index{16 * KV} : kp_given;
  __m512 acc[R];
  for (int r = 0; r < R; ++r) acc[r] = _mm512_setzero_ps();
  if constexpr (KV > 0) {
    for (int v = 0; v < KV; ++v) {
      for (int r = 0; r < R; ++r) acc[r] = _mm512_dpbf16_ps(acc[r], __m512bh(_mm512_loadu_si512(a + r * kp + 16 * v)), bv[v]);
    }
  } else {
    Index p = 0;
    for (; p + 16 <= kp; p += 16) {
      const __m512bh bp = __m512bh(_mm512_loadu_si512(b + p));
      for (int r = 0; r < R; ++r) acc[r] = _mm512_dpbf16_ps(acc[r], __m512bh(_mm512_loadu_si512(a + r * kp + p)), bp);
    }
    if (p < kp) {
      const __mmask16 lanes = __mmask16((1u << (kp - p)) - 1u);
      const __m512bh bp = __m512bh(_mm512_maskz_loadu_epi32(lanes, b + p));
      for (int r = 0; r < R; ++r) acc[r] = _mm512_dpbf16_ps(acc[r], __m512bh(_mm512_maskz_loadu_epi32(lanes, a + r * kp + p)), bp);
    }
  }
  for (int r = 0; r < R; ++r) c[r] = _mm512_reduce_add_ps(acc[r]);
}

// One column of gemm_dot_bf16: rows sixteen at a time (16 chains keep vdpbf16ps's pipes full
// while A streams from L2), then eight, then the last 1 to 7.
template <int KV>
inline void dot_column_bf16(Index m, const std::uint32_t* a, const std::uint32_t* b, Index kp_given, float* c) {
  const Index kp = KV > 0 ? Index{16 * KV} : kp_given;
  __m512bh bv[KV > 0 ? KV : 1];
  for (int v = 0; v < KV; ++v) bv[v] = __m512bh(_mm512_loadu_si512(b + 16 * v));
  Index i = 0;
  for (; i + 16 <= m; i += 16) dot_rows_bf16<16, KV>(a + i * kp, b, bv, kp, c + i);
  if (i + 8 <= m) {
    dot_rows_bf16<8, KV>(a + i * kp, b, bv, kp, c + i);
    i += 8;
  }
  switch (m - i) {
    case 7: dot_rows_bf16<7, KV>(a + i * kp, b, bv, kp, c + i); break;
    case 6: dot_rows_bf16<6, KV>(a + i * kp, b, bv, kp, c + i); break;
    case 5: dot_rows_bf16<5, KV>(a + i * kp, b, bv, kp, c + i); break;
    case 4: dot_rows_bf16<4, KV>(a + i * kp, b, bv, kp, c + i); break;
    case 3: dot_rows_bf16<3, KV>(a + i * kp, b, bv, kp, c + i); break;
    case 2: dot_rows_bf16<2, KV>(a + i * kp, b, bv, kp, c + i); break;
    case 1: dot_rows_bf16<1, KV>(a + i * kp, b, bv, kp, c + i); break;
    default: break;
  }
}
#endif

#if defined(SAC_SIMD_AVX512)
// The 16 x 16 block of 32-bit entries in r transposed in registers: afterwards lane i of
// r[transposed_row(j)] is the block's entry (i, j), that is lane j of r[i] before.
inline void transpose16_registers(__m512 (&r)[16]) {
  __m512 t[16];
  for (int i = 0; i < 8; ++i) {  // interleave pairs of rows, 32-bit elements
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int i = 0; i < 4; ++i) {  // then 64-bit pairs
    for (int h = 0; h < 2; ++h) {
      const __m512d x = _mm512_castps_pd(t[4 * i + h]), y = _mm512_castps_pd(t[4 * i + 2 + h]);
      r[4 * i + h] = _mm512_castpd_ps(_mm512_unpacklo_pd(x, y));
      r[4 * i + 2 + h] = _mm512_castpd_ps(_mm512_unpackhi_pd(x, y));
    }
  }
  for (int i = 0; i < 2; ++i) {  // then 128-bit lanes, twice
    for (int h = 0; h < 4; ++h) {
      t[8 * i + h] = _mm512_shuffle_f32x4(r[8 * i + h], r[8 * i + 4 + h], 0x88);
      t[8 * i + 4 + h] = _mm512_shuffle_f32x4(r[8 * i + h], r[8 * i + 4 + h], 0xdd);
    }
  }
  for (int h = 0; h < 8; ++h) {
    r[h] = _mm512_shuffle_f32x4(t[h], t[8 + h], 0x88);
    r[8 + h] = _mm512_shuffle_f32x4(t[h], t[8 + h], 0xdd);
  }
}
// Where transpose16_registers leaves column j of the block: the 64-bit step swaps columns 1 and 2 (mod 4).
constexpr int transposed_row(int j) { return (j & 3) == 1 ? j + 1 : (j & 3) == 2 ? j - 1 : j; }

// out(j, i) = in(i, j) for one block of `in` (rows ldi apart; rows of `out` ldo apart): 16 x 16
// when Full, else h x w (h, w <= 16), whose masked loads and stores touch the block's entries only.
template <bool Full>
inline void transpose16(const float* in, Index ldi, float* out, Index ldo, int h = 16, int w = 16) {
  __m512 r[16];
  const auto lanes = [](int n) { return __mmask16((1u << n) - 1u); };  // the first n of 16 lanes
  for (int i = 0; i < 16; ++i) {
    if constexpr (Full) {
      r[i] = _mm512_loadu_ps(in + i * ldi);
    } else {
      r[i] = i < h ? _mm512_maskz_loadu_ps(lanes(w), in + i * ldi) : _mm512_setzero_ps();
    }
  }
  transpose16_registers(r);
  for (int i = 0; i < 16; ++i) {
    const int column = transposed_row(i);  // (its own inverse)
    if constexpr (Full) {
      _mm512_storeu_ps(out + column * ldo, r[i]);
    } else if (column < w) {
      _mm512_mask_storeu_ps(out + column * ldo, lanes(h), r[i]);
    }
  }
}

// to_lane_columns for one 16 x 16 block (rows ldi apart), as transpose16<true>; returns a bit for
// each column of the block with an entry that is infinite or NaN (0 when all are finite).
inline unsigned lane_block(const float* in, Index ldi, float* out, Index ldo) {
  __m512 r[16];
  __mmask16 bad = 0;
  const __m512 largest = _mm512_set1_ps(std::numeric_limits<float>::max());
  for (int i = 0; i < 16; ++i) {
    r[i] = _mm512_loadu_ps(in + i * ldi);
    bad |= _mm512_cmp_ps_mask(_mm512_abs_ps(r[i]), largest, _CMP_NLE_UQ);  // |w| > max or NaN
  }
  transpose16_registers(r);
  for (int i = 0; i < 16; ++i) _mm512_storeu_ps(out + transposed_row(i) * ldo, r[i]);
  return bad;
}

#if defined(__AVX512BF16__)
// interleave_bf16_row_major for one block of 16 rows and 32 columns of a row-major matrix (rows
// lda apart): each row's 32 floats rounded into 16 words of pairs, then the 16 x 16 words
// transposed in registers, so that word q of the block's rows lands at out + q ldo.
inline void pair_block16(const float* a, Index lda, std::uint32_t* out, Index ldo) {
  __m512 v[16];
  for (int r = 0; r < 16; ++r) {
    v[r] = _mm512_castsi512_ps(__m512i(_mm512_cvtne2ps_pbh(_mm512_loadu_ps(a + r * lda + 16), _mm512_loadu_ps(a + r * lda))));
  }
  transpose16_registers(v);
  for (int q = 0; q < 16; ++q) _mm512_storeu_si512(out + q * ldo, _mm512_castps_si512(v[transposed_row(q)]));
}
#endif

// Where column j of a block of 16 rows of C entries (row-major, so C vectors of 16 floats) finds
// its lanes: lane r is entry p = j + r C, held in vector p / 16 at lane p % 16. The pair of
// vectors (2q, 2q + 1) serves the lanes whose p lies in [32 q, 32 q + 32), at index p % 32.
template <int C>
struct Deinterleave {
  static constexpr int pairs = (C + 1) / 2;            ///< pairs of vectors, the last one short when C is odd
  std::array<std::array<std::array<int, 16>, pairs>, C> index{};  ///< vpermt2ps indices per column and pair
  std::array<std::array<unsigned, pairs>, C> lanes{};  ///< the lanes each pair serves, per column
};
template <int C>
constexpr Deinterleave<C> deinterleave = [] {
  Deinterleave<C> d;
  for (int j = 0; j < C; ++j) {
    for (int q = 0; q < Deinterleave<C>::pairs; ++q) {
      for (int r = 0; r < 16; ++r) {
        const int p = j + r * C - 32 * q;
        d.index[j][q][r] = p & 31;
        if (p >= 0 && p < 32) d.lanes[j][q] |= 1u << r;
      }
    }
  }
  return d;
}();

// to_column_major for rows a multiple of 16 and C columns (2 to 8: the input layers of 3 and 4
// features): each block of 16 rows is C contiguous vectors, sorted into C columns by permutes in
// registers. Six times faster than the 16-lane gathers it replaced at 256 x 3 (34 against 195 ns).
template <int C>
inline void columns_by_permutes(Index rows, const float* in, float* out) {
  constexpr Deinterleave<C> const& d = deinterleave<C>;
  for (Index i = 0; i < rows; i += 16) {
    __m512 v[C];
    for (int q = 0; q < C; ++q) v[q] = _mm512_loadu_ps(in + i * C + 16 * q);
    for (int j = 0; j < C; ++j) {
      __m512 column = _mm512_setzero_ps();
      for (int q = 0; q < Deinterleave<C>::pairs; ++q) {
        const __m512i index = _mm512_loadu_si512(d.index[j][q].data());
        const __m512 sorted = _mm512_permutex2var_ps(v[2 * q], index, v[2 * q + 1 < C ? 2 * q + 1 : 2 * q]);
        column = _mm512_mask_mov_ps(column, __mmask16(d.lanes[j][q]), sorted);
      }
      _mm512_storeu_ps(out + j * rows + i, column);
    }
  }
}

#elif defined(SAC_SIMD_AVX2)
// out(j, i) = in(i, j) for one 8 x 8 block (rows of `in` ldi apart, rows of `out` ldo apart).
inline void transpose8(const float* in, Index ldi, float* out, Index ldo) {
  __m256 r[8];
  for (int i = 0; i < 8; ++i) r[i] = _mm256_loadu_ps(in + i * ldi);
  transpose8_registers(r);
  for (int j = 0; j < 8; ++j) _mm256_storeu_ps(out + j * ldo, r[j]);
}

// to_lane_columns for one 8 x 8 block (rows ldi apart), as transpose8; returns a bit for each
// column of the block with an entry that is infinite or NaN (0 when all are finite).
inline unsigned lane_block(const float* in, Index ldi, float* out, Index ldo) {
  __m256 r[8];
  __m256 bad = _mm256_setzero_ps();
  const __m256 largest = _mm256_set1_ps(std::numeric_limits<float>::max());
  const __m256 magnitude = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fffffff));
  for (int i = 0; i < 8; ++i) {
    r[i] = _mm256_loadu_ps(in + i * ldi);
    bad = _mm256_or_ps(bad, _mm256_cmp_ps(_mm256_and_ps(r[i], magnitude), largest, _CMP_NLE_UQ));  // |w| > max or NaN
  }
  transpose8_registers(r);
  for (int j = 0; j < 8; ++j) _mm256_storeu_ps(out + j * ldo, r[j]);
  return unsigned(_mm256_movemask_ps(bad));
}
#endif

#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
// gemm_lanes's sizes, in the build's lanes w = Simd::width: the inputs lane l sums over, bit t of
// word t / 64 of its mask for input w t + l (k up to 1024 on either build), and the rows it
// takes at once, lane_mv vectors of them (lane_mv accumulators and one broadcast in the 32 zmm
// or 16 ymm registers).
inline constexpr int lane_words = 1024 / 64 / Simd::width;  // 1 on AVX-512, 2 on AVX2
inline constexpr int lane_mv = Simd::width == 16 ? 16 : 12;
inline constexpr int lane_chunk = lane_mv * Simd::width;  // rows: 256 on AVX-512, 96 on AVX2
using LaneMasks = std::array<std::array<std::uint64_t, lane_words>, Simd::width>;

// gemm_lanes for rows [0, w MV) of C (c, the rows' w MV entries) and of A's lane-major columns
// (a: column w t + l at a + l ls + t m, ls = lane_stride): for each lane l, the w MV rows' sums
// over inputs kk = w t + l in increasing t, each a chain of fused multiply-adds from +0 over the
// t in lanes[l] only (the nonzero inputs), kept in registers and stored in `sums` (row l at
// sums + lane_chunk l); then the w lane sums of every row added by Simd::reduce_add's tree
// (lanes l and l + w / 2, then l + w / 4, down to l + 1), one vector of rows at a time, and + 0.
template <int MV>
inline void lane_rows(Index m, const float* a, const float* x, Index ls, const LaneMasks& lanes, float* c, float* sums) {
  constexpr int w = Simd::width;
  for (int l = 0; l < w; ++l) {
    Simd::F acc[MV];
    for (int r = 0; r < MV; ++r) acc[r] = Simd::zero();
    for (int g = 0; g < lane_words; ++g) {
      for (std::uint64_t left = lanes[l][g]; left != 0; left &= left - 1) {
        const Index t = 64 * g + std::countr_zero(left);
        const float* column = a + l * ls + t * m;  // W(:, w t + l)
        const Simd::F xk = Simd::set1(x[w * t + l]);
        for (int r = 0; r < MV; ++r) acc[r] = Simd::fmadd(Simd::load(column + w * r), xk, acc[r]);
      }
    }
    for (int r = 0; r < MV; ++r) Simd::store(sums + lane_chunk * l + w * r, acc[r]);
  }
  for (int r = 0; r < MV; ++r) {
    Simd::F s[w];
    for (int l = 0; l < w; ++l) s[l] = Simd::load(sums + lane_chunk * l + w * r);
    for (int width = w / 2; width >= 1; width /= 2) {
      for (int l = 0; l < width; ++l) s[l] = Simd::add(s[l], s[l + width]);
    }
    Simd::store(c + w * r, Simd::add(Simd::zero(), s[0]));  // Eigen's res += sum on a zeroed res
  }
}

// lane_rows<mv> for the run-time mv in 1 .. lane_mv (the vectors of rows in a chunk of up to lane_chunk).
template <int... MV>
inline void lane_rows_of(int mv, Index m, const float* a, const float* x, Index ls, const LaneMasks& lanes, float* c,
                         float* sums, std::integer_sequence<int, MV...>) {
  ((mv == MV + 1 ? lane_rows<MV + 1>(m, a, x, ls, lanes, c, sums) : void()), ...);
}
#endif

// column_sums for V vectors of rows of C (leading dimension ldc): the V vectors of sums stay in
// registers while the columns stream past in storage order, four at a time.
template <int V>
inline void sum_strip(const float* c, Index ldc, Index n, float* out) {
  constexpr int w = Simd::width;
  Simd::F p[V];
  for (int v = 0; v < V; ++v) p[v] = Simd::load(c + w * v);
  const Index n4 = (n - 1) & ~Index{3};
  Index j = 1;
  for (; j < n4; j += 4) {
    const float* cj = c + j * ldc;
    for (int v = 0; v < V; ++v) {
      const Simd::F a = Simd::add(Simd::load(cj + w * v), Simd::load(cj + ldc + w * v));
      const Simd::F b = Simd::add(Simd::load(cj + 2 * ldc + w * v), Simd::load(cj + 3 * ldc + w * v));
      p[v] = Simd::add(p[v], Simd::add(a, b));
    }
  }
  for (; j < n; ++j) {
    for (int v = 0; v < V; ++v) p[v] = Simd::add(p[v], Simd::load(c + j * ldc + w * v));
  }
  for (int v = 0; v < V; ++v) Simd::store(out + w * v, p[v]);
}

#if defined(SAC_SIMD_AVX512)

// gemm_few_rows for N columns of C (m rows, the lanes in `rows`), each column a chain per pass
// over k of at most kc: when Quads (N a multiple of 4, every column in one of Eigen's groups of
// four), even k of the pass's first multiple of 8 into one accumulator, odd k into another, their
// sum, then the rest of the pass's k; otherwise one accumulator over the pass. Each pass's sum is
// added to those of the passes before (to +0 for the first, as Eigen's result starts from zero).
template <int N, bool Quads>
inline void few_rows_block(__mmask16 rows, Index m, const float* a, const float* b, Index k, Index kc, float* c) {
  for (Index k0 = 0; k0 < k; k0 += kc) {
    const Index end = k - k0 < kc ? k : k0 + kc, peeled_end = Quads ? k0 + ((end - k0) & ~Index{7}) : k0;
    __m512 even[N], odd[N];
    for (int j = 0; j < N; ++j) even[j] = odd[j] = _mm512_setzero_ps();
    Index kk = k0;
    for (; kk < peeled_end; kk += 2) {
      const __m512 a0 = _mm512_maskz_loadu_ps(rows, a + kk * m), a1 = _mm512_maskz_loadu_ps(rows, a + (kk + 1) * m);
      for (int j = 0; j < N; ++j) {
        even[j] = _mm512_fmadd_ps(a0, _mm512_set1_ps(b[j * k + kk]), even[j]);
        odd[j] = _mm512_fmadd_ps(a1, _mm512_set1_ps(b[j * k + kk + 1]), odd[j]);
      }
    }
    if constexpr (Quads) {
      for (int j = 0; j < N; ++j) even[j] = _mm512_add_ps(even[j], odd[j]);
    }
    for (; kk < end; ++kk) {
      const __m512 a0 = _mm512_maskz_loadu_ps(rows, a + kk * m);
      for (int j = 0; j < N; ++j) even[j] = _mm512_fmadd_ps(a0, _mm512_set1_ps(b[j * k + kk]), even[j]);
    }
    for (int j = 0; j < N; ++j) {
      const __m512 before = k0 == 0 ? _mm512_setzero_ps() : _mm512_maskz_loadu_ps(rows, c + j * m);
      _mm512_mask_storeu_ps(c + j * m, rows, _mm512_add_ps(even[j], before));
    }
  }
}

// gemm_under_four_rows for four columns of C that form one of Eigen's groups of four, M rows.
// Eigen's gebp runs a row of fewer than four with the columns as lanes: lane 4q + c of
// accumulator s (s, q < 4) sums k = 16t + 4s + q of column c over t, from +0. Here each column has
// its own 16 lanes r = 4s + q instead, the same chains. Per pass over k of at most kc (the pass's
// k relative to its start): the 16-lane chains over its first multiple of 16, the accumulators
// added as Eigen adds them, ((s0 + s1) + (s2 + s3)), then its next multiples of 4 into that sum,
// the reduction over q, ((q0 + q2) + (q1 + q3)), then its last 1 to 3 k one by one; the pass's
// sum is added to those of the passes before (to +0 for the first, as Eigen's result starts from zero).
template <int M>
inline void under_four_quad(const float* a, const float* b, Index k, Index kc, float* c) {
  for (Index k0 = 0; k0 < k; k0 += kc) {
    const Index d = k - k0 < kc ? k - k0 : kc, end16 = k0 + d / 16 * 16, end4 = k0 + d / 4 * 4, end = k0 + d;
    for (int col = 0; col < 4; ++col) {
      const float* bc = b + col * k;
      __m512 lanes[M];
      for (int i = 0; i < M; ++i) lanes[i] = _mm512_setzero_ps();
      for (Index kk = k0; kk < end16; kk += 16) {
        const __m512 x = _mm512_loadu_ps(bc + kk);
        for (int i = 0; i < M; ++i) lanes[i] = _mm512_fmadd_ps(_mm512_loadu_ps(a + i * k + kk), x, lanes[i]);
      }
      for (int i = 0; i < M; ++i) {
        const __m512 v = lanes[i];
        __m128 e = _mm_add_ps(_mm_add_ps(_mm512_extractf32x4_ps(v, 0), _mm512_extractf32x4_ps(v, 1)),
                              _mm_add_ps(_mm512_extractf32x4_ps(v, 2), _mm512_extractf32x4_ps(v, 3)));
        for (Index kk = end16; kk < end4; kk += 4) e = _mm_fmadd_ps(_mm_loadu_ps(a + i * k + kk), _mm_loadu_ps(bc + kk), e);
        const __m128 h = _mm_add_ps(e, _mm_movehl_ps(e, e));  // q0 + q2, q1 + q3
        float sum = _mm_cvtss_f32(_mm_add_ss(h, _mm_shuffle_ps(h, h, 1)));
        for (Index kk = end4; kk < end; ++kk) sum = std::fma(bc[kk], a[i * k + kk], sum);
        float& out = c[col * M + i];
        out = (k0 == 0 ? 0.0f : out) + sum;
      }
    }
  }
}
// gemm_under_four_rows for a column after the last group of four: one chain per pass, from +0.
template <int M>
inline void under_four_single(const float* a, const float* b, Index k, Index kc, float* c) {
  for (Index k0 = 0; k0 < k; k0 += kc) {
    const Index end = k - k0 < kc ? k : k0 + kc;
    for (int i = 0; i < M; ++i) {
      float sum = 0.0f;
      for (Index kk = k0; kk < end; ++kk) sum = std::fma(a[i * k + kk], b[kk], sum);
      c[i] = (k0 == 0 ? 0.0f : c[i]) + sum;
    }
  }
}
template <int M>
inline void under_four_rows(const float* a, const float* b, Index k, float* c, Index n, Index kc) {
  const Index quads = n / 4 * 4;
  Index j = 0;
  for (; j < quads; j += 4) under_four_quad<M>(a, b + j * k, k, kc, c + j * M);
  for (; j < n; ++j) under_four_single<M>(a, b + j * k, k, kc, c + j * M);
}
#endif
// gemm_broadcast's work for either element type (float, or bfloat16 pairs as std::uint32_t): C
// = A B with k steps of Step<T>, in passes of at most kc steps, then the epilogue.
template <class T>
void product(Index m, const T* a, Index lda, const T* b, Index bk, Index bn, Index k, float* c, Index n,
             const GemmEpilogue& epilogue, Index kc) {
  expects(kc >= 1 && kc <= tiled::kc, "tiled::product: kc must be 1 to tiled::kc (the packed buffer's depth)");
  if (m == 0 || n == 0) return;  // nothing to write (and A or B may hold no data to offset into)
  if (k == 0) {  // an empty sum: C = epilogue(0), and B (possibly empty, with no data) is not read
    for (Index j = 0; j < n; ++j) {
      const float* y = nullptr;
      if (epilogue.mask != nullptr) y = epilogue.mask + (epilogue.mask_columns != nullptr ? epilogue.mask_columns[j] : j) * m;
      for (Index i = 0; i < m; ++i) {
        const float v = 0.0f + (epilogue.bias != nullptr ? epilogue.bias[i] : 0.0f), r = epilogue.relu ? (0.0f > v ? 0.0f : v) : v;
        c[j * m + i] = y == nullptr || y[i] > 0.0f ? r : 0.0f;
      }
    }
    return;
  }
  // Passes over k of at most kc, so that a pass's operands stay in L2 (A in place needs no L1 fit:
  // its columns stream from L2 at a quarter of the rate the multiply-adds consume them).
  for (Index k0 = 0; k0 < k; k0 += kc) {
    const Index kb = k - k0 < kc ? k - k0 : kc;
    const bool accumulate = k0 > 0, last = k0 + kb == k;
    const T* ak = a + k0 * lda;
    const T* bk0 = b + k0 * bk;
    // The epilogue (on the last pass only) of rows r.. reads the bias and the mask from row r on.
    auto rows_from = [&](Index r) {
      return last ? GemmEpilogue{.bias = epilogue.bias != nullptr ? epilogue.bias + r : nullptr,
                                 .relu = epilogue.relu,
                                 .mask = epilogue.mask != nullptr ? epilogue.mask + r : nullptr,
                                 .mask_columns = epilogue.mask_columns}
                  : GemmEpilogue{};
    };
#if defined(SAC_SIMD_AVX2)
    if constexpr (std::is_same_v<T, float>) {
      if (kb * n > packed_above) {  // B packed in chunks of columns, each chunk past every row panel
        alignas(64) float packed[tiled::kc * packed_columns + pack_slack];
        for (Index j0 = 0; j0 < n; j0 += packed_columns) {
          const Index nb = n - j0 < packed_columns ? n - j0 : packed_columns;
          pack_b(bk0 + j0 * bn, bk, bn, kb, nb, packed);
          for (Index r = 0; r < m; r += 16) {
            row_panel_packed<2>(ak + r, lda, packed, kb, c + j0 * m + r, m, nb, accumulate, at_column(rows_from(r), j0, m));
          }
        }
        continue;
      }
    }
#endif
    constexpr Index panel = Index{Simd::width} * Simd::max_mr;  // 64 rows on AVX-512, 16 on AVX2
    Index r = 0;
    for (; r + panel <= m; r += panel) row_panel<T, Simd::max_mr>(ak + r, lda, bk0, bk, bn, kb, c + r, m, n, accumulate, rows_from(r));
    if constexpr (Simd::max_mr == 4) {
      switch ((m - r) / 16) {  // then one panel of 16, 32 or 48 rows
        case 3: row_panel<T, 3>(ak + r, lda, bk0, bk, bn, kb, c + r, m, n, accumulate, rows_from(r)); break;
        case 2: row_panel<T, 2>(ak + r, lda, bk0, bk, bn, kb, c + r, m, n, accumulate, rows_from(r)); break;
        case 1: row_panel<T, 1>(ak + r, lda, bk0, bk, bn, kb, c + r, m, n, accumulate, rows_from(r)); break;
        default: break;
      }
    }
  }
}
#endif

#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
// Bit l set for each of the simd_lanes floats from p on with a bit set besides the sign (not +-0).
inline unsigned nonzero_lanes(const float* p) {
#if defined(SAC_SIMD_AVX512)
  return _mm512_test_epi32_mask(_mm512_loadu_si512(p), _mm512_set1_epi32(0x7fffffff));
#else
  const __m256i bits = _mm256_and_si256(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)), _mm256_set1_epi32(0x7fffffff));
  return ~unsigned(_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpeq_epi32(bits, _mm256_setzero_si256())))) & 0xffu;
#endif
}
#endif

}  // namespace sac::nn::tiled

export namespace sac::nn {

/// C = A B, overwriting C: C is m x n (column-major, leading dimension m, m a multiple of 16), A
/// is m x k (column-major, leading dimension lda >= m) and B(kk, j) = b[kk * bk + j * bn]. Every
/// entry is the sum over kk = 0 .. k-1 of A(i, kk) B(kk, j) by fused multiply-adds in that order,
/// then the epilogue. (Not a template: the intrinsics it uses cannot be named from a template instantiated elsewhere.)
void gemm_broadcast(Index m, const float* a, Index lda, const float* b, Index bk, Index bn, Index k, float* c,
                    Index n, GemmEpilogue epilogue = {}) {
  expects(m % 16 == 0 && lda >= m && k >= 0 && n >= 0,
          "gemm_broadcast: m must be a multiple of 16 and at most lda; k and n must not be negative");
#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
  tiled::product(m, a, lda, b, bk, bn, k, c, n, epilogue, tiled::kc);
#else
  expects(false, "gemm_broadcast: built without AVX-512 or AVX2 (check small_gemm_available first)");
  (void)a, (void)lda, (void)b, (void)bk, (void)bn, (void)c, (void)epilogue;
#endif
}

/// True where gemm_bf16 is built (AVX512-BF16: -march=native on AMD Zen 4 and 5, Intel Cooper
/// Lake and Sapphire Rapids on); the pair conversions are built everywhere.
#if defined(__AVX512F__) && defined(__AVX512BF16__)
inline constexpr bool bf16_gemm_available = true;
#else
inline constexpr bool bf16_gemm_available = false;
#endif

/// gemm_broadcast with bfloat16 operands and float sums: twice the multiply-adds per instruction
/// (about 450 against 225 GFLOP/s on one Zen 5 core at 256 x 256 x 256). A and B hold pairs of k:
/// A is m x kp words (column-major, leading dimension lda >= m, m a multiple of 16), word (i, p)
/// holding A(i, 2p) in its low half and A(i, 2p + 1) in its high half; B's word (p, j), at
/// b[p * bk + j * bn], holds B(2p, j) and B(2p + 1, j) (to_bf16_pairs, interleave_bf16). Every
/// entry is, over p = 0 .. kp-1 in that order from +0, acc + A(i, 2p) B(2p, j) + A(i, 2p + 1) B(2p + 1, j)
/// by one vdpbf16ps (rounded as the CPU rounds it; subnormal inputs and results count as 0), then the
/// epilogue. So each entry's bits depend on neither n nor how a caller splits the columns.
void gemm_bf16(Index m, const std::uint32_t* a, Index lda, const std::uint32_t* b, Index bk, Index bn, Index kp, float* c,
               Index n, GemmEpilogue epilogue = {}) {
  expects(m % 16 == 0 && lda >= m && kp >= 0 && n >= 0,
          "gemm_bf16: m must be a multiple of 16 and at most lda; kp and n must not be negative");
#if defined(__AVX512F__) && defined(__AVX512BF16__)
  tiled::product(m, a, lda, b, bk, bn, kp, c, n, epilogue, tiled::kc / 2);  // the same 256 k per pass
#else
  expects(false, "gemm_bf16: built without AVX512-BF16 (check bf16_gemm_available first)");
  (void)a, (void)b, (void)bk, (void)bn, (void)c, (void)epilogue;
#endif
}

/// x rounded to bfloat16 (the high 16 bits of a float), to nearest with ties to even: the
/// conversion of to_bf16_pairs and interleave_bf16, vcvtneps2bf16's (a NaN stays a quiet NaN, a
/// subnormal x gives a zero of its sign).
[[nodiscard]] std::uint16_t to_bf16(float x) noexcept {
  const std::uint32_t u = std::bit_cast<std::uint32_t>(x);
  if ((u & 0x7fffffffu) > 0x7f800000u) return std::uint16_t((u >> 16) | 0x40u);  // NaN: quiet, sign and top bits kept
  if ((u & 0x7f800000u) == 0) return std::uint16_t((u >> 16) & 0x8000u);       // zero or subnormal: a signed zero
  return std::uint16_t((u + 0x7fffu + ((u >> 16) & 1u)) >> 16);
}

/// out[p] = to_bf16(in[2p]) | to_bf16(in[2p + 1]) << 16 for p < n / 2 (n even): a column of a
/// column-major matrix as B's pairs of k for gemm_bf16.
void to_bf16_pairs(const float* in, Index n, std::uint32_t* out) {
  expects(n >= 0 && n % 2 == 0, "to_bf16_pairs: n must be even and not negative");
  Index i = 0;
#if defined(__AVX512F__) && defined(__AVX512BF16__)
  for (; i + 32 <= n; i += 32) {  // 32 floats to 32 bfloat16 in order: 16 pairs
    _mm512_storeu_si512(out + i / 2, __m512i(_mm512_cvtne2ps_pbh(_mm512_loadu_ps(in + i + 16), _mm512_loadu_ps(in + i))));
  }
#endif
  for (; i < n; i += 2) out[i / 2] = std::uint32_t(to_bf16(in[i])) | std::uint32_t(to_bf16(in[i + 1])) << 16;
}

/// out[i] = to_bf16(u[i]) | to_bf16(v[i]) << 16 for i < n, or a high half of 0 where v is null:
/// two rows (or columns) of a matrix as one row of pairs for gemm_bf16.
void interleave_bf16(const float* u, const float* v, Index n, std::uint32_t* out) {
  expects(n >= 0, "interleave_bf16: n must not be negative");
  Index i = 0;
#if defined(__AVX512F__) && defined(__AVX512BF16__)
  for (; i + 16 <= n; i += 16) {
    const __m512i lo = _mm512_cvtepu16_epi32(__m256i(_mm512_cvtneps_pbh(_mm512_loadu_ps(u + i))));
    const __m512i hi = v != nullptr ? _mm512_cvtepu16_epi32(__m256i(_mm512_cvtneps_pbh(_mm512_loadu_ps(v + i)))) : _mm512_setzero_si512();
    _mm512_storeu_si512(out + i, _mm512_or_si512(lo, _mm512_slli_epi32(hi, 16)));
  }
#endif
  for (; i < n; ++i) out[i] = std::uint32_t(to_bf16(u[i])) | (v != nullptr ? std::uint32_t(to_bf16(v[i])) << 16 : 0u);
}

/// interleave_bf16 down a rows x cols column-major matrix (leading dimension rows): word (i, q)
/// at out[q * rows + i] holds a(i, 2q) and a(i, 2q + 1), the last column alone (a high half of
/// 0) when cols is odd. That is gemm_bf16's A from consecutive columns, or its B from the
/// columns of B^T (the weight gradient's x and dy, a row-major W's rows).
void interleave_bf16_columns(Index rows, Index cols, const float* a, std::uint32_t* out) {
  expects(rows >= 0 && cols >= 0, "interleave_bf16_columns: rows and cols must not be negative");
  for (Index q = 0; 2 * q < cols; ++q) {
    interleave_bf16(a + 2 * q * rows, 2 * q + 1 < cols ? a + (2 * q + 1) * rows : nullptr, rows, out + q * rows);
  }
}

/// gemm_dot with bfloat16 operands and float sums (act's single state, Products::bfloat16): C is
/// m x n (column-major, leading dimension m, any m), A's row i is kp words at a + i kp (a row-major
/// m x 2 kp matrix as to_bf16_pairs makes it: W's row i, entries 2p and 2p + 1 in word p) and B's
/// column j is kp words at b + j kp (to_bf16_pairs of a column), kp >= 1. Each entry is one dot
/// product: 16 lane sums from +0 by vdpbf16ps over words p = l, l + 16, ... (lane l), then a fixed
/// reduction tree; sixteen rows run side by side, and each entry has the bits it has when computed alone (m = 1).
void gemm_dot_bf16(Index m, const std::uint32_t* a, const std::uint32_t* b, Index kp, float* c, Index n) {
  expects(kp >= 1 && m >= 0 && n >= 0, "gemm_dot_bf16: kp must be positive; m and n must not be negative");
#if defined(__AVX512F__) && defined(__AVX512BF16__)
  for (Index j = 0; j < n; ++j) {
    switch (kp) {  // the networks' hidden widths keep B's column in registers
      case 128: tiled::dot_column_bf16<8>(m, a, b + j * kp, kp, c + j * m); break;
      case 32: tiled::dot_column_bf16<2>(m, a, b + j * kp, kp, c + j * m); break;
      default: tiled::dot_column_bf16<0>(m, a, b + j * kp, kp, c + j * m); break;
    }
  }
#else
  expects(false, "gemm_dot_bf16: built without AVX512-BF16 (check bf16_gemm_available first)");
  (void)a, (void)b, (void)c;
#endif
}

/// interleave_bf16_columns of a rows x cols row-major matrix (a W as it is), with its bits but
/// without a column-major copy first: word (i, q) at out[q * rows + i] holds a(i, 2q) and
/// a(i, 2q + 1) (a(i, j) at a[i * cols + j]), the last column alone when cols is odd. Blocks of
/// 16 rows and 32 columns are rounded and transposed in registers when rows is a multiple of 16
/// and cols of 32 (AVX512-BF16); other shapes go entry by entry.
void interleave_bf16_row_major(Index rows, Index cols, const float* a, std::uint32_t* out) {
  expects(rows >= 0 && cols >= 0, "interleave_bf16_row_major: rows and cols must not be negative");
#if defined(__AVX512F__) && defined(__AVX512BF16__)
  if (rows % 16 == 0 && cols % 32 == 0) {
    for (Index j = 0; j < cols; j += 32) {  // down each strip of 32 columns, as to_column_major
      for (Index i = 0; i < rows; i += 16) tiled::pair_block16(a + i * cols + j, cols, out + (j / 2) * rows + i, rows);
    }
    return;
  }
#endif
  for (Index q = 0; 2 * q < cols; ++q) {
    for (Index i = 0; i < rows; ++i) {
      const std::uint32_t hi = 2 * q + 1 < cols ? std::uint32_t(to_bf16(a[i * cols + 2 * q + 1])) << 16 : 0u;
      out[q * rows + i] = std::uint32_t(to_bf16(a[i * cols + 2 * q])) | hi;
    }
  }
}

/// C = A^T B for a narrow C or a single column, overwriting C: C is m x n (column-major, leading
/// dimension m, any m), A is k x m (column-major: column i, A's k entries for row i of C, starts at
/// a + i * k; that is a row-major m x k matrix as it is), B is k x n (column-major, leading
/// dimension k) and k a positive multiple of 16. Each entry is one dot product: 16 lane sums by
/// fused multiply-adds over k in order from +0, then a fixed reduction tree, then + 0; eight rows
/// run side by side, and each entry has the bits it has when computed alone (m = 1). These are the
/// bits of Eigen 3.4's matrix-vector product `A^T b` for each column b (A^T row-major, k a multiple of 16).
void gemm_dot(Index m, const float* a, const float* b, Index k, float* c, Index n) {
  expects(k >= 16 && k % 16 == 0 && m >= 0 && n >= 0,
          "gemm_dot: k must be a positive multiple of 16; m and n must not be negative");
#if defined(SAC_SIMD_AVX512)
  for (Index j = 0; j < n; ++j) {
    switch (k) {  // the networks' hidden widths keep B's column in registers
      case 256: tiled::dot_column<16>(m, a, b + j * k, k, c + j * m); break;
      case 64: tiled::dot_column<4>(m, a, b + j * k, k, c + j * m); break;
      default: tiled::dot_column<0>(m, a, b + j * k, k, c + j * m); break;
    }
  }
#elif defined(SAC_SIMD_AVX2)
  // 16 ymm hold eight rows' sums and B's vector: B's column is read from L1 as it goes.
  for (Index j = 0; j < n; ++j) tiled::dot_column<0>(m, a, b + j * k, k, c + j * m);
#else
  expects(false, "gemm_dot: built without AVX-512 or AVX2 (check small_gemm_available first)");
  (void)a, (void)b, (void)c;
#endif
}

/// Floats from one lane's columns to the next in to_lane_columns's copy of a rows x cols W: its
/// cols / simd_lanes columns, then 16 floats of padding, so that the stores of a block do not all
/// fall in one set of L1 (at 256 x 256 on AVX-512 the copy took 15-21 us without it, 7.3 us with
/// it, against 5.1 us for to_column_major: nn_bench LaneMatVec/256/256/0/2 and ToColumnMajor/256/256).
[[nodiscard]] constexpr Index lane_stride(Index rows, Index cols) noexcept { return cols / simd_lanes * rows + 16; }
/// Floats of to_lane_columns's copy of a rows x cols W: simd_lanes lane_stride(rows, cols).
[[nodiscard]] constexpr Index lane_columns_size(Index rows, Index cols) noexcept { return simd_lanes * lane_stride(rows, cols); }

/// Writes the rows x cols row-major matrix at `in` (a layer's W, rows = Out, cols = In, both
/// multiples of 16) into `out` (lane_columns_size(rows, cols) floats) column by column in
/// lane-major order, gemm_lanes's A: column kk = w t + l (w = simd_lanes; its `rows` entries
/// contiguous) at out + l lane_stride(rows, cols) + t rows, so that the columns one lane of
/// gemm_dot sums over lie side by side. By w x w blocks in registers, as to_column_major. Returns
/// whether every entry is finite (gemm_lanes skips zero inputs, so it keeps gemm_dot's bits only
/// for a finite W: an infinite weight times 0 is NaN there).
bool to_lane_columns(Index rows, Index cols, const float* in, float* out) {
  expects(rows % 16 == 0 && cols % 16 == 0 && rows >= 16 && cols >= 16, "to_lane_columns: both sizes must be positive multiples of 16");
#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
  constexpr Index w = simd_lanes;  // the block's rows and columns
  const Index tk = cols / w, ls = lane_stride(rows, cols);
  unsigned bad = 0;
  for (Index t = 0; t < tk; ++t) {
    for (Index i = 0; i < rows; i += w) bad |= tiled::lane_block(in + i * cols + w * t, cols, out + t * rows + i, ls);
  }
  return bad == 0;
#else
  expects(false, "to_lane_columns: built without AVX-512 or AVX2 (check lane_gemv_available first)");
  (void)in, (void)out;
  return false;
#endif
}

/// c = A x for one column x of k inputs, overwriting c (m entries), with gemm_dot's bits (Eigen's
/// matrix-vector product on W as it is) for a finite A: A is m x k (m and k multiples of 16, k at
/// most 1024), given twice, as to_lane_columns's copy (`a_lanes`) and row-major as it is
/// (`a_rows`, gemm_dot's A). gemm_dot's lane l of w = simd_lanes sums A(i, kk) x(kk) over
/// kk = w t + l in increasing t by fused multiply-adds from +0; a term whose x(kk) is +-0 adds a
/// product of +-0 to a sum that is never -0, which leaves it as it is. So this sums, for each
/// lane, only the columns whose input is not zero (a NaN input counts), reading those columns of
/// a_lanes alone: about half of W after a ReLU. When more than 7/8 of the inputs are nonzero,
/// gemm_dot on `a_rows` reads faster and serves instead.
void gemm_lanes(Index m, const float* a_lanes, const float* a_rows, const float* x, Index k, float* c) {
  expects(m % 16 == 0 && k % 16 == 0 && m >= 16 && k >= 16 && k <= 1024,
          "gemm_lanes: m and k must be positive multiples of 16, k at most 1024");
#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
  const Index ls = lane_stride(m, k);
  tiled::LaneMasks lanes{};  // lanes[l][t / 64] bit t % 64: x(w t + l) != 0 (or NaN), the inputs lane l sums over
  int count = 0;
#if defined(SAC_SIMD_AVX512)
  const Index tk = k / 16;
  alignas(64) std::uint32_t nonzero[64] = {};  // nonzero[t] bit l: x(16 t + l) != 0 (or NaN)
  for (Index t = 0; t < tk; ++t) nonzero[t] = _mm512_cmp_ps_mask(_mm512_loadu_ps(x + 16 * t), _mm512_setzero_ps(), _CMP_NEQ_UQ);
  for (int l = 0; l < 16; ++l) {  // transposed: 16 t at a time by a test of bit l
    const __m512i bit = _mm512_set1_epi32(1 << l);
    std::uint64_t mask = 0;
    for (Index g = 0; 16 * g < tk; ++g) {
      mask |= std::uint64_t(_mm512_test_epi32_mask(_mm512_load_si512(nonzero + 16 * g), bit)) << (16 * g);
    }
    lanes[l][0] = mask;
    count += std::popcount(mask);
  }
#else
  const Index tk = k / 8;
  alignas(32) std::uint8_t nonzero[128] = {};  // nonzero[t] bit l: x(8 t + l) != 0 (or NaN)
  for (Index t = 0; t < tk; ++t) {
    nonzero[t] = std::uint8_t(_mm256_movemask_ps(_mm256_cmp_ps(_mm256_loadu_ps(x + 8 * t), _mm256_setzero_ps(), _CMP_NEQ_UQ)));
  }
  for (int l = 0; l < 8; ++l) {  // transposed: 32 t at a time, bit l of each byte shifted to its top and gathered
    const __m128i shift = _mm_cvtsi32_si128(7 - l);
    for (Index g = 0; 32 * g < tk; ++g) {
      const __m256i bytes = _mm256_sll_epi16(_mm256_load_si256(reinterpret_cast<const __m256i*>(nonzero + 32 * g)), shift);
      const std::uint64_t bits = std::uint32_t(_mm256_movemask_epi8(bytes));
      lanes[l][g / 2] |= bits << (32 * (g % 2));
      count += std::popcount(bits);
    }
  }
#endif
  if (8 * count > 7 * k) {
    gemm_dot(m, a_rows, x, k, c, 1);
    return;
  }
  alignas(64) float sums[tiled::lane_chunk * simd_lanes];  // per lane, the sums of up to lane_chunk rows
  for (Index i = 0; i < m; i += tiled::lane_chunk) {
    const int mv = int(std::min<Index>(m - i, tiled::lane_chunk) / simd_lanes);
    tiled::lane_rows_of(mv, m, a_lanes + i, x, ls, lanes, c + i, sums, std::make_integer_sequence<int, tiled::lane_mv>{});
  }
#else
  expects(false, "gemm_lanes: built without AVX-512 or AVX2 (check lane_gemv_available first)");
  (void)a_lanes, (void)a_rows, (void)x, (void)c;
#endif
}

/// C = A B, overwriting C, for C with m = 4, 8 or 12 rows (a policy's mean and log-std heads of 2,
/// 4 or 6 actions) in Eigen 3.4's order, so with the bits of `C.noalias() = A * B` on Eigen's
/// general product (its gebp kernel): C is m x n and A m x k (both column-major, leading dimension
/// m), B k x n (column-major, leading dimension k), kc the depth of Eigen's passes over k for this
/// product (computeProductBlockingSizes; all of k at the networks' sizes). Per pass, columns in
/// Eigen's groups of four (all but the last n % 4) sum even and odd k apart over the pass's first
/// multiple of 8, then add the two and the rest; the last n % 4 sum in one chain; the passes add
/// up in order. Rows run as the lanes of one vector: Eigen ran the 12 x 256 x 256 head at about
/// 47 GFLOP/s, through its packing and its 8- and 4-float paths; this runs it at about 110.
void gemm_few_rows(Index m, const float* a, const float* b, Index k, float* c, Index n, Index kc) {
  expects((m == 4 || m == 8 || m == 12) && k >= 1 && kc >= 1 && n >= 0,
          "gemm_few_rows: m must be 4, 8 or 12; k and kc positive; n not negative");
#if defined(SAC_SIMD_AVX512)
  const __mmask16 rows = __mmask16((1u << m) - 1u);
  const Index quads = n / 4 * 4;
  Index j = 0;
  for (; j + 12 <= quads; j += 12) tiled::few_rows_block<12, true>(rows, m, a, b + j * k, k, kc, c + j * m);
  if (quads - j == 8) tiled::few_rows_block<8, true>(rows, m, a, b + j * k, k, kc, c + j * m);
  if (quads - j == 4) tiled::few_rows_block<4, true>(rows, m, a, b + j * k, k, kc, c + j * m);
  j = quads;
  switch (n - quads) {
    case 3: tiled::few_rows_block<3, false>(rows, m, a, b + j * k, k, kc, c + j * m); break;
    case 2: tiled::few_rows_block<2, false>(rows, m, a, b + j * k, k, kc, c + j * m); break;
    case 1: tiled::few_rows_block<1, false>(rows, m, a, b + j * k, k, kc, c + j * m); break;
    default: break;
  }
#else
  expects(false, "gemm_few_rows: built without AVX-512 (check head_gemm_available first)");
  (void)a, (void)b, (void)c;
#endif
}

/// C = A B, overwriting C, for C with m = 2 or 3 rows (Pendulum's policy head: the mean and log-std
/// of one action) in Eigen 3.4's order, so with the bits of `C.noalias() = A * B` on Eigen's general
/// product for two columns or more (its gebp kernel's path for rows under four): C is m x n
/// (column-major, leading dimension m), A m x k row-major (W as it is, which is how Eigen packs
/// these rows), B k x n (column-major, leading dimension k), kc the depth of Eigen's passes over k
/// (computeProductBlockingSizes). Columns in Eigen's groups of four (all but the last n % 4) sum k
/// in 16 lanes and reduce them in Eigen's order; the last n % 4 sum in one chain.
void gemm_under_four_rows(Index m, const float* a, const float* b, Index k, float* c, Index n, Index kc) {
  expects((m == 2 || m == 3) && k >= 1 && kc >= 1 && n >= 0, "gemm_under_four_rows: m must be 2 or 3; k and kc positive; n not negative");
#if defined(SAC_SIMD_AVX512)
  if (m == 2) {
    tiled::under_four_rows<2>(a, b, k, c, n, kc);
  } else {
    tiled::under_four_rows<3>(a, b, k, c, n, kc);
  }
#else
  expects(false, "gemm_under_four_rows: built without AVX-512 (check head_gemm_available first)");
  (void)a, (void)b, (void)c;
#endif
}

/// Rows [first, first + count) of to_column_major(rows, cols, in, out): those rows' entries of the
/// column-major copy are written, the others left as they are, so two threads may each write a
/// range (a staged W, each thread the rows its half of the optimiser step just wrote). Every size
/// a multiple of 16: whole 16 x 16 blocks in registers (four 8 x 8 on AVX2), as to_column_major.
void to_column_major_rows(Index rows, Index cols, const float* in, float* out, Index first, Index count) {
  expects(rows % 16 == 0 && cols % 16 == 0 && first % 16 == 0 && count % 16 == 0 && first >= 0 && count >= 0 &&
              first + count <= rows,
          "to_column_major_rows: every size must be a multiple of 16, and the rows must lie in the matrix");
  const Index last = first + count;
#if defined(SAC_SIMD_AVX512)
  for (Index j = 0; j < cols; j += 16) {  // down each strip of 16 columns
    for (Index i = first; i < last; i += 16) tiled::transpose16<true>(in + i * cols + j, cols, out + j * rows + i, rows);
  }
#elif defined(SAC_SIMD_AVX2)
  // (The 8 x 8 loop of to_column_major's edges, down strips of 16 columns instead of 8, visits the
  // same blocks in the same order, but its per-block bounds cost it the gain: nn_bench
  // ToColumnMajor, 10 alternations, fastest 13.2 against 11.4 us at 256 x 256, 0.47 against 0.28 at 64 x 64.)
  for (Index j = 0; j < cols; j += 16) {  // down each strip of 16 columns
    for (Index i = first; i < last; i += 16) {
      for (Index ii = i; ii < i + 16; ii += 8) {
        for (Index jj = j; jj < j + 16; jj += 8) tiled::transpose8(in + ii * cols + jj, cols, out + jj * rows + ii, rows);
      }
    }
  }
#else
  for (Index i = first; i < last; ++i) {
    for (Index j = 0; j < cols; ++j) out[j * rows + i] = in[i * cols + j];
  }
#endif
}

/// Writes the rows x cols row-major matrix at `in` into `out` column-major (the same matrix in the
/// other storage order): when rows is a multiple of 16 and cols 2 to 8 (the input layers of 3 and 4
/// features), by permutes of 16 rows in registers; otherwise by 16 x 16 blocks in registers, the
/// blocks at the right and bottom edges through masked loads and stores. (On AVX2: by four 8 x 8
/// blocks in registers for each 16 x 16, when both sizes are multiples of 16; otherwise by 8 x 8
/// blocks, edges entry by entry.)
void to_column_major(Index rows, Index cols, const float* in, float* out) {
  if (rows == 0 || cols == 0) return;
  if (rows == 1 || cols == 1) {  // a vector is stored the same in both orders
    std::copy(in, in + rows * cols, out);
    return;
  }
#if defined(SAC_SIMD_AVX512)
  if (rows % 16 == 0 && cols % 16 == 0) {  // whole blocks only: this loop of its own runs 64 x 64 twice as fast
    to_column_major_rows(rows, cols, in, out, 0, rows);
    return;
  }
  if (rows % 16 == 0) {
    switch (cols) {
      case 2: tiled::columns_by_permutes<2>(rows, in, out); return;
      case 3: tiled::columns_by_permutes<3>(rows, in, out); return;
      case 4: tiled::columns_by_permutes<4>(rows, in, out); return;
      case 5: tiled::columns_by_permutes<5>(rows, in, out); return;
      case 6: tiled::columns_by_permutes<6>(rows, in, out); return;
      case 7: tiled::columns_by_permutes<7>(rows, in, out); return;
      case 8: tiled::columns_by_permutes<8>(rows, in, out); return;
      default: break;
    }
  }
  for (Index j = 0; j < cols; j += 16) {  // down each strip of 16 columns (2x faster at 256 x 256 than across rows)
    const int w = cols - j < 16 ? int(cols - j) : 16;
    for (Index i = 0; i < rows; i += 16) {
      const int h = rows - i < 16 ? int(rows - i) : 16;
      if (w == 16 && h == 16) {
        tiled::transpose16<true>(in + i * cols + j, cols, out + j * rows + i, rows);
      } else {  // an edge block: e.g. the 17th to 23rd features of an input layer, or its dW's 3 or 4 rows
        tiled::transpose16<false>(in + i * cols + j, cols, out + j * rows + i, rows, h, w);
      }
    }
  }
  return;
#elif defined(SAC_SIMD_AVX2)
  // 16 x 16 blocks, four of 8 x 8 in registers: each line read and written whole.
  if (rows % 16 == 0 && cols % 16 == 0) {
    to_column_major_rows(rows, cols, in, out, 0, rows);
    return;
  }
  if (rows >= 8 && cols >= 8) {  // else no whole block (an input layer's 3 or 4 rows of dW): entry by entry below
    for (Index j = 0; j < cols; j += 8) {  // down each strip of 8 columns: whole 8 x 8 blocks in registers
      const Index w = cols - j < 8 ? cols - j : 8;
      for (Index i = 0; i < rows; i += 8) {
        const Index h = rows - i < 8 ? rows - i : 8;
        if (w == 8 && h == 8) {
          tiled::transpose8(in + i * cols + j, cols, out + j * rows + i, rows);
        } else {  // an edge block, entry by entry: e.g. an input layer's 3, 4, 17 or 23 features
          for (Index jj = j; jj < j + w; ++jj) {
            for (Index ii = i; ii < i + h; ++ii) out[jj * rows + ii] = in[ii * cols + jj];
          }
        }
      }
    }
    return;
  }
#endif
  for (Index i = 0; i < rows; ++i) {
    for (Index j = 0; j < cols; ++j) out[j * rows + i] = in[i * cols + j];
  }
}

/// out(i) = sum over j of C(i, j) for C m x n (column-major, leading dimension m, m a multiple of
/// 16): a layer's bias gradient. The sums are Eigen 3.4's `rowwise().sum()` in its order, so with
/// its bits: column 0, then ((C(i, j) + C(i, j+1)) + (C(i, j+2) + C(i, j+3))) for j = 1, 5, ...
/// while j < (n - 1) & ~3, then the last columns one by one. Eigen takes each 16 rows across every
/// column in turn (1 KB strides at 256 rows); this keeps up to 256 rows' sums in registers and reads
/// C once, in storage order.
void column_sums(Index m, const float* c, Index n, float* out) {
  expects(m % 16 == 0 && m >= 0 && n >= 0, "column_sums: m must be a multiple of 16; n must not be negative");
  if (n == 0) {
    std::fill(out, out + m, 0.0f);  // an empty sum
    return;
  }
#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
  // Strips of up to 16 vectors of rows on AVX-512 (256 rows), 8 on AVX2 (64 rows: 16 ymm in all),
  // halved while the rows left are fewer; the last strip is one 16-row block.
  constexpr int most = tiled::Simd::width == 16 ? 16 : 8;
  for (Index r = 0; r < m;) {
    int v = most;
    while (Index{v} * tiled::Simd::width > m - r) v /= 2;
    switch (v) {
      case 16:
        if constexpr (most >= 16) tiled::sum_strip<16>(c + r, m, n, out + r);
        break;
      case 8: tiled::sum_strip<8>(c + r, m, n, out + r); break;
      case 4: tiled::sum_strip<4>(c + r, m, n, out + r); break;
      case 2: tiled::sum_strip<2>(c + r, m, n, out + r); break;
      default: tiled::sum_strip<1>(c + r, m, n, out + r); break;
    }
    r += Index{v} * tiled::Simd::width;
  }
#else
  const Index n4 = (n - 1) & ~Index{3};
  for (Index i = 0; i < m; ++i) {
    float p = c[i];
    Index j = 1;
    for (; j < n4; j += 4) p += (c[j * m + i] + c[(j + 1) * m + i]) + (c[(j + 2) * m + i] + c[(j + 3) * m + i]);
    for (; j < n; ++j) p += c[j * m + i];
    out[i] = p;
  }
#endif
}

/// Words of the row sets that nonzero_rows and gather_rows take for m rows: one bit per row.
[[nodiscard]] constexpr Index row_set_words(Index m) noexcept { return (m + 63) / 64; }

/// Whether row i of a row set (bit i % 64 of word i / 64) is in it.
[[nodiscard]] constexpr bool in_row_set(const std::uint64_t* rows, Index i) noexcept { return (rows[i / 64] >> (i % 64)) & 1u; }

/// Marks in `rows` (row_set_words(m) words) the rows of y (m x n, column-major, leading dimension
/// m) with an entry other than +0 and -0 (a NaN or an infinity counts), and returns how many.
/// It stops reading columns once every row is marked: a layer's output gradient with no unit
/// switched off for the whole batch costs a few columns' reads.
Index nonzero_rows(Index m, const float* y, Index n, std::uint64_t* rows) {
  expects(m >= 0 && n >= 0, "nonzero_rows: m and n must not be negative");
  const Index words = row_set_words(m);
  std::fill(rows, rows + words, std::uint64_t{0});
  const auto count = [&] {
    Index c = 0;
    for (Index w = 0; w < words; ++w) c += std::popcount(rows[w]);
    return c;
  };
  constexpr Index chunk = 8;  // columns between the checks for "every row marked"
  for (Index j0 = 0; j0 < n; j0 += chunk) {
    const Index j1 = j0 + chunk < n ? j0 + chunk : n;
#if defined(SAC_SIMD_AVX512) || defined(SAC_SIMD_AVX2)
    if (m % simd_lanes == 0) {  // a vector of rows per test (16, or 8 on AVX2)
      for (Index j = j0; j < j1; ++j) {
        const float* column = y + j * m;
        for (Index i = 0; i < m; i += simd_lanes) rows[i / 64] |= std::uint64_t(tiled::nonzero_lanes(column + i)) << (i % 64);
      }
      if (count() == m) return m;
      continue;
    }
#endif
    for (Index i0 = 0; i0 < m; i0 += 64) {
      const Index h = m - i0 < 64 ? m - i0 : 64;
      std::uint64_t bits = rows[i0 / 64];
      for (Index j = j0; j < j1; ++j) {
        const float* column = y + j * m + i0;
        for (Index i = 0; i < h; ++i) bits |= std::uint64_t((std::bit_cast<std::uint32_t>(column[i]) & 0x7fffffffu) != 0) << i;
      }
      rows[i0 / 64] = bits;
    }
    if (count() == m) return m;
  }
  return count();
}

/// out (count x n, column-major) = the rows of y (m x n, column-major) in the row set `rows`, in
/// increasing order, where count is the number of rows in the set.
void gather_rows(Index m, const float* y, Index n, const std::uint64_t* rows, Index count, float* out) {
  expects(m >= 0 && n >= 0 && count >= 0 && count <= m, "gather_rows: m, n and count must not be negative, count at most m");
  Index j = 0;  // the columns before j are gathered (by the vector loop of the build)
#if defined(SAC_SIMD_AVX512)
  if (m % 16 == 0) {  // 16 rows at a time: the set's rows of each vector stored side by side (vcompressps)
    for (; j < n; ++j) {
      const float* column = y + j * m;
      float* o = out + j * count;
      for (Index i = 0; i < m; i += 16) {
        const auto lanes = __mmask16((rows[i / 64] >> (i % 64)) & 0xffffu);
        _mm512_mask_compressstoreu_ps(o, lanes, _mm512_loadu_ps(column + i));
        o += std::popcount(unsigned(lanes));
      }
    }
  }
#elif defined(SAC_SIMD_AVX2)
  if (m % 8 == 0 && m <= 1024) {  // 8 rows at a time: each vector's set rows moved to its front (vpermps)
    // The set is the same for every column, so each group's permutation is made once. A group's
    // store writes all 8 lanes, the set's rows first: past the column's end it writes into the
    // next column's place, which that column then overwrites; the columns with fewer than 8 floats
    // of the output after them are left to the loop below, so nothing is written past it.
    alignas(32) std::int32_t order[1024];
    int taken[1024 / 8];
    for (Index g = 0; g < m / 8; ++g) {
      const unsigned lanes = unsigned(rows[g / 8] >> (g % 8 * 8)) & 0xffu;
      int t = 0;
      for (int lane = 0; lane < 8; ++lane) {
        if ((lanes >> lane) & 1u) order[g * 8 + t++] = lane;
      }
      for (int rest = t; rest < 8; ++rest) order[g * 8 + rest] = 0;  // lanes past the set's: written over or past the end
      taken[g] = t;
    }
    for (; j < n && (n - 1 - j) * count >= 8; ++j) {
      const float* column = y + j * m;
      float* o = out + j * count;
      for (Index g = 0; g < m / 8; ++g) {
        const __m256i lanes = _mm256_load_si256(reinterpret_cast<const __m256i*>(order + g * 8));
        _mm256_storeu_ps(o, _mm256_permutevar8x32_ps(_mm256_loadu_ps(column + g * 8), lanes));
        o += taken[g];
      }
    }
  }
#endif
  for (; j < n; ++j) {  // one float at a time
    float* o = out + j * count;
    for (Index i = 0; i < m; ++i) {
      if (in_row_set(rows, i)) *o++ = y[j * m + i];
    }
  }
}

/// Whether the `count` floats from p on are all finite (no NaN, no infinity).
[[nodiscard]] bool all_finite(const float* p, Index count) {
  std::uint32_t bad = 0;
  for (Index i = 0; i < count; ++i) bad |= std::uint32_t((std::bit_cast<std::uint32_t>(p[i]) & 0x7f800000u) == 0x7f800000u);
  return bad == 0;
}

}  // namespace sac::nn
