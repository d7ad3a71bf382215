// Element-wise activations, written in terms of their output so that a layer keeps only its
// activated output for the backward pass.
module;
#include <type_traits>

export module sac.nn:activation;

export namespace sac::nn {

/// No activation (a linear output): f(x) = x.
struct Identity {
  /// Leaves y as it is.
  template <class M>
  static void forward(M&&) {}
  /// Leaves g as it is (f' = 1).
  template <class G, class Y>
  static void backward(G&&, const Y&) {}
};

/// ReLU: y = max(x, 0); dy/dx = 1 where y > 0, else 0 (PyTorch's choice at 0).
struct Relu {
  /// Applies the activation in place.
  template <class M>
  static void forward(M&& y) {
    using Scalar = typename std::decay_t<M>::Scalar;
    y = y.cwiseMax(Scalar(0));
  }
  /// g <- g * f'(x), with f'(x) read off the activated output y.
  template <class G, class Y>
  static void backward(G&& g, const Y& y) {
    using Scalar = typename std::decay_t<G>::Scalar;
    g = (y.array() > Scalar(0)).select(g, Scalar(0));
  }
};

/// Tanh: y = tanh(x); dy/dx = 1 - y^2.
struct Tanh {
  /// Applies the activation in place.
  template <class M>
  static void forward(M&& y) {
    y = y.array().tanh().matrix();
  }
  /// g <- g * (1 - y^2).
  template <class G, class Y>
  static void backward(G&& g, const Y& y) {
    using Scalar = typename std::decay_t<G>::Scalar;
    g = (g.array() * (Scalar(1) - y.array().square())).matrix();
  }
};

}  // namespace sac::nn
