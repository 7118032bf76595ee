// Fused multi-resolution hash-grid encoding for the CPU (torch C++ extension, OpenMP).
//
// Layout: table (L, T, F) float32, positions (N, 3) float32 in [0, 1], resolutions (L) int32,
// output (N, L * F). A level whose (res + 1)^3 vertices fit in T is indexed densely, else with the
// spatial hash x * 1 ^ y * 2654435761 ^ z * 805459861 (uint32 arithmetic) masked to T - 1
// (T a power of two). The forward pass is parallel over (level, block of points) pairs (each output
// element is written by one thread); the backward pass is parallel over levels, so each thread owns
// a disjoint slice of the table gradient and no atomics are needed. Both are deterministic.
#include <torch/extension.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace {

constexpr uint32_t kPrime1 = 2654435761u;
constexpr uint32_t kPrime2 = 805459861u;
constexpr int64_t kBlock = 512;

struct Corners {
  uint32_t index[8];
  float weight[8];
};

// Vertex indices and trilinear weights of the cell around one point at one level.
inline void cell_corners(const float* p, int res, bool dense, uint32_t mask, Corners& c) {
  int base[3];
  float frac[3];
  for (int d = 0; d < 3; ++d) {
    float x = p[d];
    x = x < 0.f ? 0.f : (x > 1.f ? 1.f : x);
    const float pos = x * static_cast<float>(res);
    int i = static_cast<int>(std::floor(pos));
    if (i > res - 1) i = res - 1;
    base[d] = i;
    frac[d] = pos - static_cast<float>(i);
  }
  const uint32_t stride = static_cast<uint32_t>(res) + 1u;
  for (int k = 0; k < 8; ++k) {
    const uint32_t cx = static_cast<uint32_t>(base[0] + (k & 1));
    const uint32_t cy = static_cast<uint32_t>(base[1] + ((k >> 1) & 1));
    const uint32_t cz = static_cast<uint32_t>(base[2] + ((k >> 2) & 1));
    uint32_t idx;
    if (dense) {
      idx = cx + cy * stride + cz * stride * stride;
    } else {
      idx = (cx ^ (cy * kPrime1) ^ (cz * kPrime2)) & mask;
    }
    c.index[k] = idx;
    const float wx = (k & 1) ? frac[0] : 1.f - frac[0];
    const float wy = ((k >> 1) & 1) ? frac[1] : 1.f - frac[1];
    const float wz = ((k >> 2) & 1) ? frac[2] : 1.f - frac[2];
    c.weight[k] = wx * wy * wz;
  }
}

void check_inputs(const torch::Tensor& x, const torch::Tensor& table, const torch::Tensor& res) {
  TORCH_CHECK(x.device().is_cpu() && table.device().is_cpu(), "hashgrid kernel is CPU-only");
  TORCH_CHECK(x.dim() == 2 && x.size(1) == 3, "positions must be (N, 3)");
  TORCH_CHECK(table.dim() == 3, "table must be (L, T, F)");
  TORCH_CHECK(x.scalar_type() == torch::kFloat32 && table.scalar_type() == torch::kFloat32,
              "positions and table must be float32");
  TORCH_CHECK(res.scalar_type() == torch::kInt32 && res.numel() == table.size(0),
              "resolutions must be int32 with one entry per level");
  const int64_t t = table.size(1);
  TORCH_CHECK(t > 0 && (t & (t - 1)) == 0, "table size must be a power of two");
}

template <int F>
void forward_impl(const float* x, const float* table, const int32_t* res, float* out, int64_t n,
                  int levels, int64_t t) {
  const uint32_t mask = static_cast<uint32_t>(t - 1);
  const int64_t blocks = (n + kBlock - 1) / kBlock;
  // Level by level, not block by block: one level's table (1 MB at T = 2^17, F = 2) stays in
  // cache while every point reads it, where the 12 tables of a block-first order (12 MB) did not
  // fit this machine's 8 MB L3 (0.58x the forward's time on the training step's samples).
#pragma omp parallel for schedule(static) collapse(2)
  for (int l = 0; l < levels; ++l) {
    for (int64_t b = 0; b < blocks; ++b) {
      const int r = res[l];
      const bool dense = static_cast<int64_t>(r + 1) * (r + 1) * (r + 1) <= t;
      const float* tab = table + static_cast<int64_t>(l) * t * F;
      const int64_t end = std::min(n, (b + 1) * kBlock);
      Corners c;
      for (int64_t i = b * kBlock; i < end; ++i) {
        cell_corners(x + 3 * i, r, dense, mask, c);
        float acc[F];
        for (int f = 0; f < F; ++f) acc[f] = 0.f;
        for (int k = 0; k < 8; ++k) {
          const float* e = tab + static_cast<int64_t>(c.index[k]) * F;
          for (int f = 0; f < F; ++f) acc[f] += c.weight[k] * e[f];
        }
        float* o = out + i * levels * F + l * F;
        for (int f = 0; f < F; ++f) o[f] = acc[f];
      }
    }
  }
}

template <int F>
void backward_impl(const float* x, const float* grad_out, const int32_t* res, float* grad_table,
                   int64_t n, int levels, int64_t t) {
  const uint32_t mask = static_cast<uint32_t>(t - 1);
#pragma omp parallel for schedule(dynamic, 1)
  for (int l = 0; l < levels; ++l) {
    const int r = res[l];
    const bool dense = static_cast<int64_t>(r + 1) * (r + 1) * (r + 1) <= t;
    float* g = grad_table + static_cast<int64_t>(l) * t * F;
    // Zeroed here, by the thread that fills it, rather than by torch::zeros beforehand: the
    // slice is then already in this core's cache when the scatter-adds start (a separate fill
    // of the whole table measured ~6 % of a training step).
    std::fill(g, g + t * F, 0.f);
    Corners c;
    for (int64_t i = 0; i < n; ++i) {
      const float* go = grad_out + i * levels * F + l * F;
      bool zero = true;
      for (int f = 0; f < F; ++f) zero = zero && (go[f] == 0.f);
      if (zero) continue;
      cell_corners(x + 3 * i, r, dense, mask, c);
      // An entry's F features as one vector: one load, multiply-add and store per corner
      // instead of F (0.8x the backward's time for F = 2; the same sums, bit for bit).
      typedef float entry __attribute__((vector_size(F * sizeof(float))));
      entry gv;
      __builtin_memcpy(&gv, go, sizeof(entry));
      for (int k = 0; k < 8; ++k) {
        float* e = g + static_cast<int64_t>(c.index[k]) * F;
        entry ev;
        __builtin_memcpy(&ev, e, sizeof(entry));
        ev += c.weight[k] * gv;
        __builtin_memcpy(e, &ev, sizeof(entry));
      }
    }
  }
}

#define DISPATCH_F(F_VALUE, ...)                                     \
  switch (F_VALUE) {                                                 \
    case 1: { constexpr int F = 1; __VA_ARGS__; break; }             \
    case 2: { constexpr int F = 2; __VA_ARGS__; break; }             \
    case 4: { constexpr int F = 4; __VA_ARGS__; break; }             \
    case 8: { constexpr int F = 8; __VA_ARGS__; break; }             \
    default: TORCH_CHECK(false, "features per level must be 1, 2, 4 or 8"); \
  }

}  // namespace

torch::Tensor hashgrid_forward(torch::Tensor x, torch::Tensor table, torch::Tensor res) {
  check_inputs(x, table, res);
  x = x.contiguous();
  table = table.contiguous();
  res = res.contiguous();
  const int64_t n = x.size(0);
  const int levels = static_cast<int>(table.size(0));
  const int64_t t = table.size(1);
  const int feats = static_cast<int>(table.size(2));
  auto out = torch::empty({n, levels * feats}, x.options());
  DISPATCH_F(feats, forward_impl<F>(x.data_ptr<float>(), table.data_ptr<float>(),
                                    res.data_ptr<int32_t>(), out.data_ptr<float>(), n, levels, t));
  return out;
}

torch::Tensor hashgrid_backward(torch::Tensor x, torch::Tensor grad_out, torch::Tensor res,
                                int64_t table_size, int64_t feats) {
  TORCH_CHECK(grad_out.scalar_type() == torch::kFloat32, "grad must be float32");
  x = x.contiguous();
  grad_out = grad_out.contiguous();
  res = res.contiguous();
  const int64_t n = x.size(0);
  const int levels = static_cast<int>(res.numel());
  TORCH_CHECK(grad_out.size(0) == n && grad_out.size(1) == levels * feats, "grad shape mismatch");
  auto grad_table = torch::empty({levels, table_size, feats}, x.options());  // zeroed per level
  DISPATCH_F(static_cast<int>(feats),
             backward_impl<F>(x.data_ptr<float>(), grad_out.data_ptr<float>(),
                              res.data_ptr<int32_t>(), grad_table.data_ptr<float>(), n, levels,
                              table_size));
  return grad_table;
}

// Both release the GIL while they run (they touch only tensor memory), as PyTorch's own
// operators do: other Python threads (a second trainer, a simulator) run meanwhile.
PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("forward", &hashgrid_forward, "hash-grid encoding forward (CPU)",
        py::call_guard<py::gil_scoped_release>());
  m.def("backward", &hashgrid_backward, "hash-grid encoding backward w.r.t. the table (CPU)",
        py::call_guard<py::gil_scoped_release>());
}
