// A libtorch custom autograd function for Y = W . H with a fixed sparse CSR matrix W and a
// dense H: forward runs libtorch's CSR x dense product, backward computes dL/dH = W^T . G with
// a precomputed CSR copy of W^T. (libtorch's own backward of mm(csr, dense) multiplies with
// W.t(), a CSC view, which is many times slower on CPU.) No gradient for W or W^T.
//
// tch exposes no custom autograd functions, so this is called through a C ABI with the
// torch::Tensor pointers tch/torch-sys use (torch-sys: `typedef torch::Tensor *tensor`).
#include <torch/csrc/autograd/custom_function.h>
#include <ATen/ATen.h>

#include <cstdlib>
#include <cstring>
#include <exception>

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

struct CsrMatmul : public torch::autograd::Function<CsrMatmul> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& h, const at::Tensor& w,
                            const at::Tensor& wt) {
    ctx->saved_data["wt"] = wt;
    return at::mm(w, h);
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    at::Tensor wt = ctx->saved_data["wt"].toTensor();
    at::Tensor g = grads[0];
    at::Tensor gh;
    if (g.defined()) {
      gh = at::mm(wt, g.contiguous());
    }
    return {gh, at::Tensor(), at::Tensor()};
  }
};

char* dup_message(const char* msg) {
  size_t n = std::strlen(msg);
  char* out = static_cast<char*>(std::malloc(n + 1));
  if (out != nullptr) std::memcpy(out, msg, n + 1);
  return out;
}

}  // namespace

extern "C" {

// Returns a new tensor (owned by the caller) or nullptr with *err set to a malloc'd message.
at::Tensor* flypipe_csr_matmul(const at::Tensor* h, const at::Tensor* w, const at::Tensor* wt,
                               char** err) {
  *err = nullptr;
  try {
    return new at::Tensor(CsrMatmul::apply(*h, *w, *wt));
  } catch (const std::exception& e) {
    *err = dup_message(e.what());
  } catch (...) {
    *err = dup_message("unknown C++ exception");
  }
  return nullptr;
}

void flypipe_free_error(char* err) { std::free(err); }

}  // extern "C"
