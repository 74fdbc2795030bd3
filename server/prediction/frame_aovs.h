// What a rendered frame's AOV file says of each pixel that predictions and trials use: the
// object id and the technique that shaded it. The file is opened only as the node wrote it (no
// symlink in its place, same real path): outputs live where others can replace them.
#ifndef RENDERNODE_SERVER_PREDICTION_FRAME_AOVS_H_
#define RENDERNODE_SERVER_PREDICTION_FRAME_AOVS_H_

#include <cstdint>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

namespace rendernode::server {

struct FrameAovs {
  int width = 0, height = 0;
  std::vector<uint32_t> ids;                 // Object::id per pixel; 0 = background
  std::vector<uint8_t> technique;            // index into technique_names per pixel
  std::vector<std::string> technique_names;  // {"path"} for files older than the channel
};

// DATA_LOSS naming the file when it is unusable, unreadable or has no id channel.
absl::StatusOr<FrameAovs> ReadFrameAovs(const std::string& aov_exr);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_PREDICTION_FRAME_AOVS_H_
