// Fused small MLPs for the CPU (torch C++ extension, OpenMP): Linear, ReLU, ..., Linear.
//
// The NeRF's MLPs are 10 to 32 wide and see 30k-70k samples a step. PyTorch runs them as one
// GEMM per layer with the activations of all samples in memory between layers, and MKL reaches a
// small fraction of the CPU's peak on such skinny shapes. Here each thread takes blocks of
// kBlock samples through every layer while they are in its L1 cache, in vectors of 8 floats
// (GCC/Clang vector extensions: AVX with -march=native, narrower registers elsewhere) over a
// layer's outputs (forward, weight gradient) or inputs (input gradient), with rows or inputs
// taken a few at a time so that about eight accumulators are in flight. Layers narrower than a
// vector (the density's and colour's outputs) are dot products over their inputs instead.
// Widths are padded to whole vectors with zeros inside the kernel only. On the 2-core AMD EPYC
// the NeRF's MLPs took 0.6-0.7 of PyTorch's time, forward and backward, at one thread.
//
// Layout: x (N, in) float32; weights[l] (out_l, in_l) and biases[l] (out_l) as nn.Linear holds
// them; ReLU after every layer but the last. The forward pass returns the output and every hidden
// layer's post-ReLU activations (N, out_l), which the backward pass reads (a hidden unit's ReLU
// passed its gradient where its activation is not <= 0; NaN passes both ways, as in torch.relu).
//
// Determinism: the weight and bias gradients are summed per chunk of kChunk samples (fixed, not
// per thread), then over the chunks in order, so the result is the same for any thread count.
#include <torch/extension.h>

#include <algorithm>
#include <cstdint>
#include <vector>

namespace {

constexpr int64_t kBlock = 32;    // samples taken through all layers at once (L1-resident)
constexpr int64_t kChunk = 1024;  // samples per partial sum of the parameter gradients
constexpr int kLanes = 8;         // floats per vector (one AVX register)
constexpr int kMaxGroups = 8;     // widest layer: kMaxGroups * kLanes = 64 units

typedef float vec __attribute__((vector_size(kLanes * sizeof(float))));

inline vec load(const float* p) {
  vec v;
  __builtin_memcpy(&v, p, sizeof(vec));
  return v;
}
inline void store(float* p, vec v) { __builtin_memcpy(p, &v, sizeof(vec)); }
inline vec broadcast(float x) { return vec{} + x; }
inline int64_t groups(int64_t width) { return (width + kLanes - 1) / kLanes; }

// Calls body.template operator()<G>() with G = groups(width) as a compile-time constant.
template <typename Body>
void dispatch_groups(int64_t width, Body&& body) {
  switch (groups(width)) {
    case 1: body.template operator()<1>(); break;
    case 2: body.template operator()<2>(); break;
    case 3: body.template operator()<3>(); break;
    case 4: body.template operator()<4>(); break;
    case 5: body.template operator()<5>(); break;
    case 6: body.template operator()<6>(); break;
    case 7: body.template operator()<7>(); break;
    case 8: body.template operator()<8>(); break;
    default: TORCH_CHECK(false, "fused MLP layers are at most ", kMaxGroups * kLanes, " wide");
  }
}

// One layer's weights, zero-padded to whole vectors: wt (in, G_out * 8) for the forward pass and
// the weight gradient, w (out, G_in * 8) for the input gradient; bias (G_out * 8).
struct Layer {
  int64_t in, out, in_pad, out_pad;
  std::vector<float> wt, w, bias;
  bool narrow() const { return out < kLanes; }
  // Floats of its weight gradient as kept per chunk: (out, in_pad) if narrow, else (in, out_pad).
  int64_t grad_size() const { return narrow() ? out * in_pad : in * out_pad; }
};

Layer pack_layer(const torch::Tensor& weight, const torch::Tensor* bias) {
  Layer layer;
  layer.out = weight.size(0);
  layer.in = weight.size(1);
  layer.in_pad = groups(layer.in) * kLanes;
  layer.out_pad = groups(layer.out) * kLanes;
  auto w = weight.contiguous();
  const float* wp = w.data_ptr<float>();
  layer.wt.assign(layer.in * layer.out_pad, 0.f);
  layer.w.assign(layer.out * layer.in_pad, 0.f);
  for (int64_t j = 0; j < layer.out; ++j)
    for (int64_t k = 0; k < layer.in; ++k) {
      layer.wt[k * layer.out_pad + j] = wp[j * layer.in + k];
      layer.w[j * layer.in_pad + k] = wp[j * layer.in + k];
    }
  layer.bias.assign(layer.out_pad, 0.f);
  if (bias != nullptr) {
    auto b = bias->contiguous();
    std::copy(b.data_ptr<float>(), b.data_ptr<float>() + layer.out, layer.bias.begin());
  }
  return layer;
}

// Rows processed together so that a layer keeps about eight independent vector accumulators in
// flight (a fused multiply-add's latency is four to five of its issue slots).
template <int G>
constexpr int kRowsTogether = G >= 4 ? 2 : (G == 3 ? 2 : (G == 2 ? 4 : 8));

// y[p, :] = bias + sum_k a[p, k] * wt[k, :] (then ReLU) for rows p0 .. p0 + R - 1.
template <int G, int R>
inline void rows_forward(const Layer& L, const float* a, int64_t p0, bool relu, float* y) {
  const vec zero{};
  vec acc[R][G];
  for (int r = 0; r < R; ++r)
    for (int g = 0; g < G; ++g) acc[r][g] = load(L.bias.data() + g * kLanes);
  for (int64_t k = 0; k < L.in; ++k) {
    const float* w = L.wt.data() + k * G * kLanes;
    vec wk[G];
    for (int g = 0; g < G; ++g) wk[g] = load(w + g * kLanes);
    for (int r = 0; r < R; ++r) {
      const vec ak = broadcast(a[(p0 + r) * L.in_pad + k]);
      for (int g = 0; g < G; ++g) acc[r][g] += ak * wk[g];
    }
  }
  for (int r = 0; r < R; ++r)
    for (int g = 0; g < G; ++g) {
      if (relu) acc[r][g] = acc[r][g] < zero ? zero : acc[r][g];  // NaN passes, as in torch.relu
      store(y + (p0 + r) * G * kLanes + g * kLanes, acc[r][g]);
    }
}

inline float horizontal_sum(vec v) {
  float s = 0.f;
  for (int i = 0; i < kLanes; ++i) s += v[i];
  return s;
}

// A layer narrower than a vector (the density's or the colour's output): per row and output, a
// dot product over the inputs with w (out, in_pad), instead of mostly-empty output vectors.
template <int GI>
void narrow_forward(const Layer& L, const float* a, int64_t rows, bool relu, float* y) {
  for (int64_t p = 0; p < rows; ++p) {
    for (int64_t j = 0; j < L.out; ++j) {
      vec acc{};
      for (int q = 0; q < GI; ++q)
        acc += load(a + p * L.in_pad + q * kLanes) * load(L.w.data() + j * L.in_pad + q * kLanes);
      const float v = L.bias[j] + horizontal_sum(acc);
      y[p * L.out_pad + j] = relu && v < 0.f ? 0.f : v;
    }
    for (int64_t j = L.out; j < L.out_pad; ++j) y[p * L.out_pad + j] = 0.f;
  }
}

// Its parameter gradient, kept as (out, in_pad) then the bias (out_pad): gw[j, :] += g[p, j] *
// a[p, :].
template <int GI>
void narrow_param_grad(const Layer& L, const float* a, const float* g, int64_t rows, float* gw,
                       float* gb) {
  for (int64_t j = 0; j < L.out; ++j) {
    vec acc[GI];
    for (int q = 0; q < GI; ++q) acc[q] = load(gw + j * L.in_pad + q * kLanes);
    float b = gb[j];
    for (int64_t p = 0; p < rows; ++p) {
      const float gj = g[p * L.out_pad + j];
      b += gj;
      const vec gv = broadcast(gj);
      for (int q = 0; q < GI; ++q) acc[q] += gv * load(a + p * L.in_pad + q * kLanes);
    }
    for (int q = 0; q < GI; ++q) store(gw + j * L.in_pad + q * kLanes, acc[q]);
    gb[j] = b;
  }
}

// The layer's forward pass over a block's rows (rows of a and y padded to whole vectors).
template <int G>
void layer_forward(const Layer& L, const float* a, int64_t rows, bool relu, float* y) {
  constexpr int R = kRowsTogether<G>;
  int64_t p = 0;
  for (; p + R <= rows; p += R) rows_forward<G, R>(L, a, p, relu, y);
  for (; p < rows; ++p) rows_forward<G, 1>(L, a, p, relu, y);
}

// gwt[k, :] += sum_p a[p, k] * g[p, :] and gb += sum_p g[p, :] over the block's rows. Inputs k
// are taken K at a time, each with its own accumulators, for independent chains.
template <int G>
void layer_param_grad(const Layer& L, const float* a, const float* g, int64_t rows, float* gwt,
                      float* gb) {
  constexpr int K = kRowsTogether<G>;
  auto inputs = [&]<int KK>(int64_t k0) {
    vec acc[KK][G];
    for (int kk = 0; kk < KK; ++kk)
      for (int q = 0; q < G; ++q) acc[kk][q] = load(gwt + (k0 + kk) * G * kLanes + q * kLanes);
    for (int64_t p = 0; p < rows; ++p) {
      vec gp[G];
      for (int q = 0; q < G; ++q) gp[q] = load(g + p * G * kLanes + q * kLanes);
      for (int kk = 0; kk < KK; ++kk) {
        const vec ak = broadcast(a[p * L.in_pad + k0 + kk]);
        for (int q = 0; q < G; ++q) acc[kk][q] += ak * gp[q];
      }
    }
    for (int kk = 0; kk < KK; ++kk)
      for (int q = 0; q < G; ++q) store(gwt + (k0 + kk) * G * kLanes + q * kLanes, acc[kk][q]);
  };
  int64_t k = 0;
  for (; k + K <= L.in; k += K) inputs.template operator()<K>(k);
  for (; k < L.in; ++k) inputs.template operator()<1>(k);
  vec acc[G];
  for (int q = 0; q < G; ++q) acc[q] = load(gb + q * kLanes);
  for (int64_t p = 0; p < rows; ++p)
    for (int q = 0; q < G; ++q) acc[q] += load(g + p * G * kLanes + q * kLanes);
  for (int q = 0; q < G; ++q) store(gb + q * kLanes, acc[q]);
}

// d[p, :] = sum_j g[p, j] * w[j, :] for rows p0 .. p0 + R - 1, zeroed where the layer's input
// (post-ReLU, `mask`) is not > 0; mask is null for the MLP's own input.
template <int GI, int R>
inline void rows_input_grad(const Layer& L, const float* g, int64_t p0, const float* mask,
                            float* d) {
  const vec zero{};
  vec acc[R][GI];
  for (int r = 0; r < R; ++r)
    for (int q = 0; q < GI; ++q) acc[r][q] = zero;
  for (int64_t j = 0; j < L.out; ++j) {
    const float* w = L.w.data() + j * GI * kLanes;
    vec wj[GI];
    for (int q = 0; q < GI; ++q) wj[q] = load(w + q * kLanes);
    for (int r = 0; r < R; ++r) {
      const vec gj = broadcast(g[(p0 + r) * L.out_pad + j]);
      for (int q = 0; q < GI; ++q) acc[r][q] += gj * wj[q];
    }
  }
  for (int r = 0; r < R; ++r)
    for (int q = 0; q < GI; ++q) {
      if (mask != nullptr) {
        const vec m = load(mask + (p0 + r) * GI * kLanes + q * kLanes);
        acc[r][q] = m <= zero ? zero : acc[r][q];
      }
      store(d + (p0 + r) * GI * kLanes + q * kLanes, acc[r][q]);
    }
}

template <int GI>
void layer_input_grad(const Layer& L, const float* g, int64_t rows, const float* mask, float* d) {
  constexpr int R = kRowsTogether<GI>;
  int64_t p = 0;
  for (; p + R <= rows; p += R) rows_input_grad<GI, R>(L, g, p, mask, d);
  for (; p < rows; ++p) rows_input_grad<GI, 1>(L, g, p, mask, d);
}

// Rows [first, first + rows) of src (width cols) into dst with rows padded to `pad` floats.
void load_rows(const float* src, int64_t cols, int64_t first, int64_t rows, int64_t pad,
               float* dst) {
  for (int64_t p = 0; p < rows; ++p) {
    const float* s = src + (first + p) * cols;
    float* d = dst + p * pad;
    std::copy(s, s + cols, d);
    std::fill(d + cols, d + pad, 0.f);
  }
}

void store_rows(const float* src, int64_t pad, int64_t rows, int64_t cols, float* dst) {
  for (int64_t p = 0; p < rows; ++p) std::copy(src + p * pad, src + p * pad + cols, dst + p * cols);
}

void check_layers(const torch::Tensor& x, const std::vector<torch::Tensor>& weights) {
  TORCH_CHECK(x.device().is_cpu(), "fused MLP kernel is CPU-only");
  TORCH_CHECK(x.dim() == 2 && x.scalar_type() == torch::kFloat32, "input must be (N, in) float32");
  TORCH_CHECK(!weights.empty(), "at least one layer");
  int64_t in = x.size(1);
  for (size_t l = 0; l < weights.size(); ++l) {
    TORCH_CHECK(weights[l].dim() == 2 && weights[l].size(1) == in &&
                    weights[l].scalar_type() == torch::kFloat32,
                "layer ", l, ": weight must be (out, ", in, ") float32");
    TORCH_CHECK(weights[l].size(0) <= kMaxGroups * kLanes && in <= kMaxGroups * kLanes,
                "layer ", l, ": at most ", kMaxGroups * kLanes, " units wide");
    in = weights[l].size(0);
  }
}

}  // namespace

std::vector<torch::Tensor> mlp_forward(torch::Tensor x, std::vector<torch::Tensor> weights,
                                       std::vector<torch::Tensor> biases) {
  check_layers(x, weights);
  TORCH_CHECK(biases.size() == weights.size(), "one bias per weight");
  for (size_t l = 0; l < weights.size(); ++l)
    TORCH_CHECK(biases[l].numel() == weights[l].size(0) &&
                    biases[l].scalar_type() == torch::kFloat32,
                "layer ", l, ": bias must have one float32 per output");
  x = x.contiguous();
  const int64_t n = x.size(0);
  const int64_t layers = static_cast<int64_t>(weights.size());
  std::vector<Layer> net;
  std::vector<torch::Tensor> acts;
  for (int64_t l = 0; l < layers; ++l) {
    net.push_back(pack_layer(weights[l], &biases[l]));
    acts.push_back(torch::empty({n, net.back().out}, x.options()));
  }
  const float* xp = x.data_ptr<float>();
  const int64_t blocks = (n + kBlock - 1) / kBlock;
#pragma omp parallel
  {
    std::vector<float> a(kBlock * kMaxGroups * kLanes), y(kBlock * kMaxGroups * kLanes);
#pragma omp for schedule(static)
    for (int64_t blk = 0; blk < blocks; ++blk) {
      const int64_t first = blk * kBlock;
      const int64_t rows = std::min(kBlock, n - first);
      load_rows(xp, net[0].in, first, rows, net[0].in_pad, a.data());
      for (int64_t l = 0; l < layers; ++l) {
        const Layer& L = net[l];
        if (L.narrow()) {
          dispatch_groups(L.in, [&]<int GI>() {
            narrow_forward<GI>(L, a.data(), rows, l + 1 < layers, y.data());
          });
        } else {
          dispatch_groups(L.out, [&]<int G>() {
            layer_forward<G>(L, a.data(), rows, l + 1 < layers, y.data());
          });
        }
        store_rows(y.data(), L.out_pad, rows, L.out, acts[l].data_ptr<float>() + first * L.out);
        std::swap(a, y);
      }
    }
  }
  return acts;  // hidden activations, then the output (last)
}

// Gradients of the loss w.r.t. the input (if need_input_grad), the weights and the biases, from
// the output's gradient and the hidden layers' activations (mlp_forward's, less its output).
std::vector<torch::Tensor> mlp_backward(torch::Tensor x, std::vector<torch::Tensor> hidden,
                                        std::vector<torch::Tensor> weights,
                                        torch::Tensor grad_out, bool need_input_grad) {
  check_layers(x, weights);
  const int64_t layers = static_cast<int64_t>(weights.size());
  TORCH_CHECK(static_cast<int64_t>(hidden.size()) == layers - 1,
              "one hidden activation per layer but the last");
  x = x.contiguous();
  grad_out = grad_out.contiguous();
  const int64_t n = x.size(0);
  std::vector<Layer> net;
  for (int64_t l = 0; l < layers; ++l) {
    net.push_back(pack_layer(weights[l], nullptr));
    if (l + 1 < layers) {
      hidden[l] = hidden[l].contiguous();
      TORCH_CHECK(hidden[l].size(0) == n && hidden[l].size(1) == net[l].out,
                  "hidden activation ", l, " has the wrong shape");
    }
  }
  TORCH_CHECK(grad_out.size(0) == n && grad_out.size(1) == net.back().out, "grad shape mismatch");

  // Per chunk, per layer: the weight gradient (Layer::grad_size) then the bias gradient.
  std::vector<int64_t> offset{0};
  for (const Layer& L : net) offset.push_back(offset.back() + L.grad_size() + L.out_pad);
  const int64_t chunks = std::max<int64_t>(1, (n + kChunk - 1) / kChunk);
  std::vector<float> partial(static_cast<size_t>(chunks * offset.back()), 0.f);
  auto grad_x = need_input_grad ? torch::empty({n, net[0].in}, x.options()) : torch::Tensor();
  const float* xp = x.data_ptr<float>();
  const float* gop = grad_out.data_ptr<float>();
  const int64_t width = kBlock * kMaxGroups * kLanes;

#pragma omp parallel
  {
    // acts[l]: the block's input to layer l (acts[0] = x), rows padded to whole vectors.
    std::vector<std::vector<float>> acts(layers, std::vector<float>(width));
    std::vector<float> g(width), g_in(width);
#pragma omp for schedule(static)
    for (int64_t c = 0; c < chunks; ++c) {
      float* part = partial.data() + c * offset.back();
      const int64_t chunk_end = std::min(n, (c + 1) * kChunk);
      for (int64_t first = c * kChunk; first < chunk_end; first += kBlock) {
        const int64_t rows = std::min(kBlock, chunk_end - first);
        load_rows(xp, net[0].in, first, rows, net[0].in_pad, acts[0].data());
        for (int64_t l = 1; l < layers; ++l)
          load_rows(hidden[l - 1].data_ptr<float>(), net[l].in, first, rows, net[l].in_pad,
                    acts[l].data());
        load_rows(gop, net.back().out, first, rows, net.back().out_pad, g.data());
        for (int64_t l = layers - 1; l >= 0; --l) {
          const Layer& L = net[l];
          float* gw = part + offset[l];
          if (L.narrow()) {
            dispatch_groups(L.in, [&]<int GI>() {
              narrow_param_grad<GI>(L, acts[l].data(), g.data(), rows, gw, gw + L.grad_size());
            });
          } else {
            dispatch_groups(L.out, [&]<int G>() {
              layer_param_grad<G>(L, acts[l].data(), g.data(), rows, gw, gw + L.grad_size());
            });
          }
          if (l == 0 && !need_input_grad) break;
          const float* mask = l > 0 ? acts[l].data() : nullptr;
          dispatch_groups(L.in, [&]<int GI>() {
            layer_input_grad<GI>(L, g.data(), rows, mask, g_in.data());
          });
          if (l == 0) {
            store_rows(g_in.data(), L.in_pad, rows, L.in, grad_x.data_ptr<float>() + first * L.in);
          } else {
            std::swap(g, g_in);
          }
        }
      }
    }
  }

  std::vector<torch::Tensor> result{need_input_grad ? grad_x : torch::Tensor()};
  for (int64_t l = 0; l < layers; ++l) {
    const Layer& L = net[l];
    std::vector<float> sum(L.grad_size() + L.out_pad, 0.f);
    for (int64_t c = 0; c < chunks; ++c) {
      const float* part = partial.data() + c * offset.back() + offset[l];
      for (size_t i = 0; i < sum.size(); ++i) sum[i] += part[i];
    }
    auto gw = torch::empty({L.out, L.in}, x.options());
    auto gb = torch::empty({L.out}, x.options());
    float* gwp = gw.data_ptr<float>();
    for (int64_t j = 0; j < L.out; ++j)
      for (int64_t k = 0; k < L.in; ++k)
        gwp[j * L.in + k] = L.narrow() ? sum[j * L.in_pad + k] : sum[k * L.out_pad + j];
    std::copy(sum.begin() + L.grad_size(), sum.begin() + L.grad_size() + L.out,
              gb.data_ptr<float>());
    result.push_back(gw);
    result.push_back(gb);
  }
  return result;  // grad_x (undefined if not asked), then per layer grad_w, grad_b
}

// Both release the GIL while they run, as the hash-grid kernel does.
PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("forward", &mlp_forward, "fused MLP forward (CPU): hidden activations, then output",
        py::call_guard<py::gil_scoped_release>());
  m.def("backward", &mlp_backward, "fused MLP backward (CPU): grad_x, then grad_w, grad_b per layer",
        py::call_guard<py::gil_scoped_release>());
}
