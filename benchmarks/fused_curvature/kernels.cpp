// A prototype, not part of the package (benchmarks/fused_curvature_prototype.py builds and times it): fused
// curvature products of a two-hidden-layer MLP policy mean, per task.
//
// The same maths as MLPCache.forward_tangent / backward_tangent / backward in sb3_meta/common/mlp_curvature.py,
// for one task and one block of samples at a time: the hidden layers' products go to BLAS, and every element-wise
// pass, the narrow products of the first and last layers and the accumulations run in loops over the block while
// it is in cache, with no temporary tensors and no Python in between. Tasks are split over torch's threads; each task's
// sums are taken by one thread in a fixed order, so results do not depend on the thread count.
//
// Per-block tensors are [n_tasks, block, features], contiguous: x (the first layer's input with a ones column),
// h0 and h1 (the hidden layers' outputs with a ones column), d1_0 and d1_1 (the activations' derivatives).
// Weights are [n_tasks, out, in]; tangents are [W | b] matrices [n_tasks, out, in + 1].

#include <torch/extension.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <vector>

extern "C" {
void sgemm_(const char*, const char*, const int*, const int*, const int*, const float*, const float*, const int*,
            const float*, const int*, const float*, float*, const int*);
void dgemm_(const char*, const char*, const int*, const int*, const int*, const double*, const double*, const int*,
            const double*, const int*, const double*, double*, const int*);
}

namespace {

using Tensors = std::vector<torch::Tensor>;

inline void blas_gemm(const char* ta, const char* tb, const int* m, const int* n, const int* k, const float* alpha,
                      const float* a, const int* lda, const float* b, const int* ldb, const float* beta, float* c,
                      const int* ldc) {
  sgemm_(ta, tb, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
}

inline void blas_gemm(const char* ta, const char* tb, const int* m, const int* n, const int* k, const double* alpha,
                      const double* a, const int* lda, const double* b, const int* ldb, const double* beta, double* c,
                      const int* ldc) {
  dgemm_(ta, tb, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc);
}

// Row-major C[M, N] = op(A) op(B) + beta C, as the column-major C^T = op(B)^T op(A)^T.
template <typename T>
void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, const T* A, int64_t lda, const T* B,
          int64_t ldb, T beta, T* C, int64_t ldc) {
  const char ta = trans_b ? 'T' : 'N', tb = trans_a ? 'T' : 'N';
  const int m = static_cast<int>(N), n = static_cast<int>(M), k = static_cast<int>(K);
  const int la = static_cast<int>(ldb), lb = static_cast<int>(lda), lc = static_cast<int>(ldc);
  const T one = 1;
  blas_gemm(&ta, &tb, &m, &n, &k, &one, B, &la, A, &lb, &beta, C, &lc);
}

template <typename T>
const T* task_ptr(const torch::Tensor& tensor, int64_t task) {
  return tensor.data_ptr<T>() + task * tensor.stride(0);
}

template <typename T>
T* task_ptr(torch::Tensor& tensor, int64_t task) {
  return tensor.data_ptr<T>() + task * tensor.stride(0);
}

// The forward tangent of one block: rz0 = x D0^T, rh0 = d1_0 * rz0, rz1 = h0 D1^T + rh0 W1^T, rh1 = d1_1 * rz1,
// and the output's r_mean = h1 D2^T + rh1 W2^T.
template <typename T>
void forward_tangent(int64_t B, int64_t I, int64_t H0, int64_t H1, int64_t O, const T* x, const T* h0, const T* h1,
                     const T* d10, const T* d11, const T* W1, const T* W2, const T* D0T, const T* D1, const T* D2,
                     T* rz0, T* rh0, T* rz1, T* rh1, T* r_mean) {
  for (int64_t b = 0; b < B; ++b) {
    T* r = rz0 + b * H0;
    std::fill(r, r + H0, T(0));
    for (int64_t c = 0; c < I; ++c) {
      const T xv = x[b * I + c];
      const T* column = D0T + c * H0;
      for (int64_t h = 0; h < H0; ++h) r[h] += xv * column[h];
    }
    const T* d = d10 + b * H0;
    T* rh = rh0 + b * H0;
    for (int64_t h = 0; h < H0; ++h) rh[h] = d[h] * r[h];
  }
  gemm<T>(false, true, B, H1, H0 + 1, h0, H0 + 1, D1, H0 + 1, T(0), rz1, H1);
  gemm<T>(false, true, B, H1, H0, rh0, H0, W1, H0, T(1), rz1, H1);
  for (int64_t i = 0; i < B * H1; ++i) rh1[i] = d11[i] * rz1[i];
  for (int64_t b = 0; b < B; ++b) {
    const T* h1r = h1 + b * (H1 + 1);
    const T* rhr = rh1 + b * H1;
    for (int64_t o = 0; o < O; ++o) {
      const T* d2 = D2 + o * (H1 + 1);
      const T* w2 = W2 + o * H1;
      T acc = d2[H1];
      for (int64_t h = 0; h < H1; ++h) acc += h1r[h] * d2[h] + rhr[h] * w2[h];
      r_mean[b * O + o] = acc;
    }
  }
}

// G0 += g0^T x, kept transposed ([I, H0]) so that the inner loop runs over H0.
template <typename T>
void add_first_layer_grad(int64_t B, int64_t I, int64_t H0, const T* x, const T* g0, T* G0T) {
  for (int64_t b = 0; b < B; ++b) {
    const T* g = g0 + b * H0;
    for (int64_t c = 0; c < I; ++c) {
      const T xv = x[b * I + c];
      T* column = G0T + c * H0;
      for (int64_t h = 0; h < H0; ++h) column[h] += xv * g[h];
    }
  }
}

struct Shapes {
  int64_t n, I, H0, H1, O;
};

Shapes shapes_of(const Tensors& x, const Tensors& d10, const Tensors& d11, const torch::Tensor& W2) {
  TORCH_CHECK(!x.empty() && x.size() == d10.size() && x.size() == d11.size(), "one tensor per block of each kind");
  return {x[0].size(0), x[0].size(2), d10[0].size(2), d11[0].size(2), W2.size(1)};
}

// One thread's buffers for a block: the forward tangent's, the backward pass's at the two hidden layers (back1,
// back0), and the first layer's tangent and gradient, transposed.
template <typename T>
struct Scratch {
  std::vector<T> rz0, rh0, rz1, rh1, back1, back0, r_mean, D0T, G0T;
  Scratch(const Tensors& x, const Shapes& s) {
    int64_t most = 0;
    for (const auto& block : x) most = std::max(most, block.size(1));
    for (auto* buffer : {&rz0, &rh0, &back0}) buffer->resize(most * s.H0);
    for (auto* buffer : {&rz1, &rh1, &back1}) buffer->resize(most * s.H1);
    r_mean.resize(most * s.O);
    D0T.resize(s.I * s.H0);
    G0T.resize(s.I * s.H0);
  }
};

template <typename T>
void transpose_first_layer(const T* D0, int64_t H0, int64_t I, T* D0T) {
  for (int64_t h = 0; h < H0; ++h)
    for (int64_t c = 0; c < I; ++c) D0T[c * H0 + h] = D0[h * I + c];
}

template <typename T>
void store_first_layer(const T* G0T, int64_t H0, int64_t I, T* G0) {
  for (int64_t h = 0; h < H0; ++h)
    for (int64_t c = 0; c < I; ++c) G0[h * I + c] = G0T[c * H0 + h];
}

// S v on every block: mlp_curvature._inner_loss_hessian_block summed over the blocks (folded: without the terms
// fold_first_layer adds).
template <typename T>
void inner_loss_hessian(const Tensors& x, const Tensors& h0, const Tensors& h1, const Tensors& d10,
                        const Tensors& d11, const Tensors& qd20, const Tensors& qd21, const Tensors& g1,
                        const Tensors& g2, const Tensors& diff, const Tensors& w_inv_var, const torch::Tensor& W1,
                        const torch::Tensor& W2, const torch::Tensor& D0, const torch::Tensor& D1,
                        const torch::Tensor& D2, const torch::Tensor& sigma, bool folded, torch::Tensor& G0,
                        torch::Tensor& G1, torch::Tensor& G2, torch::Tensor& G_log_std) {
  const Shapes s = shapes_of(x, d10, d11, W2);
  at::parallel_for(0, s.n, 1, [&](int64_t begin, int64_t end) {
    Scratch<T> buffers(x, s);
    auto &rz0 = buffers.rz0, &rh0 = buffers.rh0, &rz1 = buffers.rz1, &rh1 = buffers.rh1;
    auto &rg1 = buffers.back1, &rq1 = buffers.back0, &r_mean = buffers.r_mean;
    auto &D0T = buffers.D0T, &G0T = buffers.G0T;
    for (int64_t t = begin; t < end; ++t) {
      const T *w1 = task_ptr<T>(W1, t), *w2 = task_ptr<T>(W2, t), *d1 = task_ptr<T>(D1, t), *d2 = task_ptr<T>(D2, t);
      const T* sg = task_ptr<T>(sigma, t);
      T *G1t = task_ptr<T>(G1, t), *G2t = task_ptr<T>(G2, t), *Gls = task_ptr<T>(G_log_std, t);
      transpose_first_layer(task_ptr<T>(D0, t), s.H0, s.I, D0T.data());
      std::fill(G0T.begin(), G0T.end(), T(0));
      for (size_t k = 0; k < x.size(); ++k) {
        const int64_t B = x[k].size(1);
        const T *xb = task_ptr<T>(x[k], t), *h0b = task_ptr<T>(h0[k], t), *h1b = task_ptr<T>(h1[k], t);
        const T *d11b = task_ptr<T>(d11[k], t), *q1b = task_ptr<T>(qd21[k], t), *g2b = task_ptr<T>(g2[k], t);
        const T *diffb = task_ptr<T>(diff[k], t), *wb = task_ptr<T>(w_inv_var[k], t);
        forward_tangent<T>(B, s.I, s.H0, s.H1, s.O, xb, h0b, h1b, task_ptr<T>(d10[k], t), d11b, w1, w2, D0T.data(),
                           d1, d2, rz0.data(), rh0.data(), rz1.data(), rh1.data(), r_mean.data());
        for (int64_t b = 0; b < B; ++b) {
          const T* h1r = h1b + b * (s.H1 + 1);
          const T* rhr = rh1.data() + b * s.H1;
          T* rq = rg1.data() + b * s.H1;
          std::fill(rq, rq + s.H1, T(0));
          for (int64_t o = 0; o < s.O; ++o) {
            const int64_t i = b * s.O + o;
            const T dv = diffb[i], wv = wb[i], g = g2b[i], rm = r_mean[i];
            const T rg = wv * (rm - 2 * dv * sg[o]);
            Gls[o] += 2 * wv * dv * (dv * sg[o] - rm);
            T* G2o = G2t + o * (s.H1 + 1);
            for (int64_t h = 0; h < s.H1; ++h) G2o[h] += rg * h1r[h] + g * rhr[h];
            G2o[s.H1] += rg;
            const T* d2o = d2 + o * (s.H1 + 1);
            const T* w2o = w2 + o * s.H1;
            for (int64_t h = 0; h < s.H1; ++h) rq[h] += g * d2o[h] + rg * w2o[h];
          }
          const T* d = d11b + b * s.H1;
          const T* q = q1b + b * s.H1;
          const T* rz = rz1.data() + b * s.H1;
          for (int64_t h = 0; h < s.H1; ++h) rq[h] = rq[h] * d[h] + q[h] * rz[h];
        }
        gemm<T>(true, false, s.H1, s.H0 + 1, B, rg1.data(), s.H1, h0b, s.H0 + 1, T(1), G1t, s.H0 + 1);
        if (folded) {
          gemm<T>(false, false, B, s.H0, s.H1, rg1.data(), s.H1, w1, s.H0, T(0), rq1.data(), s.H0);
        } else {
          const T* g1b = task_ptr<T>(g1[k], t);
          gemm<T>(true, false, s.H1, s.H0, B, g1b, s.H1, rh0.data(), s.H0, T(1), G1t, s.H0 + 1);
          gemm<T>(false, false, B, s.H0, s.H1, g1b, s.H1, d1, s.H0 + 1, T(0), rq1.data(), s.H0);
          gemm<T>(false, false, B, s.H0, s.H1, rg1.data(), s.H1, w1, s.H0, T(1), rq1.data(), s.H0);
        }
        const T *d10b = task_ptr<T>(d10[k], t), *q0b = task_ptr<T>(qd20[k], t);
        for (int64_t i = 0; i < B * s.H0; ++i) rq1[i] = rq1[i] * d10b[i] + q0b[i] * rz0[i];
        add_first_layer_grad(B, s.I, s.H0, xb, rq1.data(), G0T.data());
      }
      store_first_layer(G0T.data(), s.H0, s.I, task_ptr<T>(G0, t));
    }
  });
}

// F u on every block: mlp_curvature._fisher_block summed over the blocks, without its log_std term.
template <typename T>
void fisher(const Tensors& x, const Tensors& h0, const Tensors& h1, const Tensors& d10, const Tensors& d11,
            const Tensors& mean_weights, const torch::Tensor& W1, const torch::Tensor& W2, const torch::Tensor& D0,
            const torch::Tensor& D1, const torch::Tensor& D2, torch::Tensor& G0, torch::Tensor& G1,
            torch::Tensor& G2) {
  const Shapes s = shapes_of(x, d10, d11, W2);
  at::parallel_for(0, s.n, 1, [&](int64_t begin, int64_t end) {
    Scratch<T> buffers(x, s);
    auto &rz0 = buffers.rz0, &rh0 = buffers.rh0, &rz1 = buffers.rz1, &rh1 = buffers.rh1;
    auto &g1 = buffers.back1, &q0 = buffers.back0, &r_mean = buffers.r_mean;
    auto &D0T = buffers.D0T, &G0T = buffers.G0T;
    for (int64_t t = begin; t < end; ++t) {
      const T *w1 = task_ptr<T>(W1, t), *w2 = task_ptr<T>(W2, t), *d1 = task_ptr<T>(D1, t), *d2 = task_ptr<T>(D2, t);
      T *G1t = task_ptr<T>(G1, t), *G2t = task_ptr<T>(G2, t);
      transpose_first_layer(task_ptr<T>(D0, t), s.H0, s.I, D0T.data());
      std::fill(G0T.begin(), G0T.end(), T(0));
      for (size_t k = 0; k < x.size(); ++k) {
        const int64_t B = x[k].size(1);
        const T *xb = task_ptr<T>(x[k], t), *h0b = task_ptr<T>(h0[k], t), *h1b = task_ptr<T>(h1[k], t);
        const T *d10b = task_ptr<T>(d10[k], t), *d11b = task_ptr<T>(d11[k], t), *mw = task_ptr<T>(mean_weights[k], t);
        forward_tangent<T>(B, s.I, s.H0, s.H1, s.O, xb, h0b, h1b, d10b, d11b, w1, w2, D0T.data(), d1, d2, rz0.data(),
                           rh0.data(), rz1.data(), rh1.data(), r_mean.data());
        for (int64_t b = 0; b < B; ++b) {
          const T* h1r = h1b + b * (s.H1 + 1);
          T* g = g1.data() + b * s.H1;
          std::fill(g, g + s.H1, T(0));
          for (int64_t o = 0; o < s.O; ++o) {
            const T go = mw[b * s.O + o] * r_mean[b * s.O + o];
            T* G2o = G2t + o * (s.H1 + 1);
            for (int64_t h = 0; h <= s.H1; ++h) G2o[h] += go * h1r[h];
            const T* w2o = w2 + o * s.H1;
            for (int64_t h = 0; h < s.H1; ++h) g[h] += go * w2o[h];
          }
          const T* d = d11b + b * s.H1;
          for (int64_t h = 0; h < s.H1; ++h) g[h] *= d[h];
        }
        gemm<T>(true, false, s.H1, s.H0 + 1, B, g1.data(), s.H1, h0b, s.H0 + 1, T(1), G1t, s.H0 + 1);
        gemm<T>(false, false, B, s.H0, s.H1, g1.data(), s.H1, w1, s.H0, T(0), q0.data(), s.H0);
        for (int64_t i = 0; i < B * s.H0; ++i) q0[i] *= d10b[i];
        add_first_layer_grad(B, s.I, s.H0, xb, q0.data(), G0T.data());
      }
      store_first_layer(G0T.data(), s.H0, s.I, task_ptr<T>(G0, t));
    }
  });
}

void check(const Tensors& tensors, const torch::Tensor& like, const char* name) {
  for (const auto& t : tensors) {
    TORCH_CHECK(t.is_contiguous() && t.dim() == 3 && t.scalar_type() == like.scalar_type() && t.device().is_cpu(),
                name, ": contiguous CPU [n_tasks, block, features] tensors of the parameters' dtype");
  }
}

void check(const torch::Tensor& t, const torch::Tensor& like, const char* name) {
  TORCH_CHECK(t.is_contiguous() && t.scalar_type() == like.scalar_type() && t.device().is_cpu(), name,
              ": a contiguous CPU tensor of the parameters' dtype");
}

Tensors inner_loss_hessian_product(const Tensors& x, const Tensors& h0, const Tensors& h1, const Tensors& d10,
                                   const Tensors& d11, const Tensors& qd20, const Tensors& qd21, const Tensors& g1,
                                   const Tensors& g2, const Tensors& diff, const Tensors& w_inv_var,
                                   const torch::Tensor& W1, const torch::Tensor& W2, const torch::Tensor& D0,
                                   const torch::Tensor& D1, const torch::Tensor& D2, const torch::Tensor& sigma,
                                   bool folded) {
  for (const auto* list : {&x, &h0, &h1, &d10, &d11, &qd20, &qd21, &g2, &diff, &w_inv_var}) check(*list, W1, "blocks");
  if (!folded) check(g1, W1, "g1");
  for (const auto* t : {&W2, &D0, &D1, &D2, &sigma}) check(*t, W1, "weights and tangents");
  auto G0 = torch::zeros_like(D0), G1 = torch::zeros_like(D1), G2 = torch::zeros_like(D2),
       G_log_std = torch::zeros_like(sigma);
  AT_DISPATCH_FLOATING_TYPES(W1.scalar_type(), "inner_loss_hessian_product", [&] {
    inner_loss_hessian<scalar_t>(x, h0, h1, d10, d11, qd20, qd21, g1, g2, diff, w_inv_var, W1, W2, D0, D1, D2, sigma,
                                 folded, G0, G1, G2, G_log_std);
  });
  return {G0, G1, G2, G_log_std};
}

Tensors fisher_product(const Tensors& x, const Tensors& h0, const Tensors& h1, const Tensors& d10, const Tensors& d11,
                       const Tensors& mean_weights, const torch::Tensor& W1, const torch::Tensor& W2,
                       const torch::Tensor& D0, const torch::Tensor& D1, const torch::Tensor& D2) {
  for (const auto* list : {&x, &h0, &h1, &d10, &d11, &mean_weights}) check(*list, W1, "blocks");
  for (const auto* t : {&W2, &D0, &D1, &D2}) check(*t, W1, "weights and tangents");
  auto G0 = torch::zeros_like(D0), G1 = torch::zeros_like(D1), G2 = torch::zeros_like(D2);
  AT_DISPATCH_FLOATING_TYPES(W1.scalar_type(), "fisher_product", [&] {
    fisher<scalar_t>(x, h0, h1, d10, d11, mean_weights, W1, W2, D0, D1, D2, G0, G1, G2);
  });
  return {G0, G1, G2};
}

}  // namespace

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("inner_loss_hessian_product", &inner_loss_hessian_product, py::call_guard<py::gil_scoped_release>());
  m.def("fisher_product", &fisher_product, py::call_guard<py::gil_scoped_release>());
}
