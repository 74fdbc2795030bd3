// A cancellation flag shared between a host and a render: every long loop of a frame (sample
// passes, tiles, pixels, a technique's preparation) checks it.
#ifndef RENDERNODE_RENDERER_CORE_CANCELLATION_H_
#define RENDERNODE_RENDERER_CORE_CANCELLATION_H_

#include <atomic>

namespace rendernode::renderer {

// Thread-safe.
class CancellationToken {
 public:
  void Cancel() { cancelled_.store(true, std::memory_order_relaxed); }
  bool IsCancelled() const { return cancelled_.load(std::memory_order_relaxed); }

 private:
  std::atomic<bool> cancelled_{false};
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_CORE_CANCELLATION_H_
