// Checkpoint files: an Accumulation on disk, so that a frame interrupted by a drain, a restart
// or a crash continues from its last completed sample pass.
//
// Format (little-endian, version 1): "RNCKPT01", u32 key length, key bytes, i32 width, height,
// frame, samples_done, u8 has_performance, i64 rays, nonfinite, f64 render_seconds, then the
// arrays (radiance sums as 3 floats, rng states as u64, each PI channel as floats), then the
// CRC-32 of everything before it. Written to a temporary file, flushed with fsync and renamed,
// so a crash leaves either the previous checkpoint or the new one, never a torn file.
#ifndef RENDERNODE_RENDERER_IO_CHECKPOINT_H_
#define RENDERNODE_RENDERER_IO_CHECKPOINT_H_

#include <string>

#include <absl/status/statusor.h>

#include "renderer/film/frame_images.h"

namespace rendernode::renderer {

// `key` names what the state belongs to (job, frame, settings); ReadCheckpoint refuses a file
// written under another key. RESOURCE_EXHAUSTED when the disk is full (nothing is replaced),
// INTERNAL for other write errors.
absl::Status WriteCheckpoint(const std::string& path,
                             const std::string& key,
                             const Accumulation& state);

// NOT_FOUND if there is no file, DATA_LOSS if it is truncated or corrupt, FAILED_PRECONDITION
// if it was written under another key.
absl::StatusOr<Accumulation> ReadCheckpoint(const std::string& path, const std::string& key);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_CHECKPOINT_H_
