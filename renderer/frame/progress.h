// How the host follows and stops a render: a cancellation token it fires, and a progress sink
// the frame loop reports to (Cycles' session/output-driver split: the renderer never prints).
#ifndef RENDERNODE_RENDERER_FRAME_PROGRESS_H_
#define RENDERNODE_RENDERER_FRAME_PROGRESS_H_

#include <cstdint>

#include "renderer/core/cancellation.h"
#include "renderer/core/tile.h"
#include "renderer/film/frame_images.h"

namespace rendernode::renderer {

struct TileProgress {
  int frame = 0;
  TileRect tile;
  int tiles_done = 0;
  int tiles_total = 0;
  int64_t samples_done = 0;
  int64_t samples_total = 0;
};

// Receives progress from render threads. Implementations must be thread-safe and fast: they
// are called from the worker threads between tiles.
class ProgressSink {
 public:
  virtual ~ProgressSink() = default;
  virtual void OnFrameStarted(int frame, int tiles_total, int64_t samples_total) {}
  virtual void OnTileDone(const TileProgress& progress) {}
  // After every sample pass but the last, from the thread that called RenderFrame, with no
  // render thread running. Return false to stop: RenderFrame then returns ABORTED and `state`
  // (valid during the call only) is the point to continue from.
  virtual bool OnPassDone(const Accumulation& state) { return true; }
  // Render threads for the next pass (0: the renderer's own count); polled before every pass.
  virtual int PassThreads() { return 0; }
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FRAME_PROGRESS_H_
