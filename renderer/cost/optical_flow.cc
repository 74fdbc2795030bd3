#include "renderer/cost/optical_flow.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace rendernode::renderer {

absl::StatusOr<DenseFlow> LucasKanadeFlow(const std::vector<float>& previous,
                                          const std::vector<float>& current,
                                          int width,
                                          int height) {
  if (previous.size() != current.size() ||
      previous.size() != static_cast<size_t>(width) * static_cast<size_t>(height)) {
    return absl::InvalidArgumentError("optical flow needs two images of the given size");
  }
  cv::Mat prev_f(height, width, CV_32F, const_cast<float*>(previous.data()));
  cv::Mat cur_f(height, width, CV_32F, const_cast<float*>(current.data()));
  cv::Mat prev8, cur8;
  prev_f.convertTo(prev8, CV_8U, 255.0);
  cur_f.convertTo(cur8, CV_8U, 255.0);
  // Track from the current frame back to the previous one: the backward field directly.
  std::vector<cv::Point2f> here;
  cv::goodFeaturesToTrack(cur8, here, /*maxCorners=*/2000, /*qualityLevel=*/0.01,
                          /*minDistance=*/4);
  if (here.empty()) {
    return absl::FailedPreconditionError("no trackable features in the image");
  }
  std::vector<cv::Point2f> there;
  std::vector<unsigned char> status;
  std::vector<float> error;
  cv::calcOpticalFlowPyrLK(cur8, prev8, here, there, status, error, cv::Size(21, 21), 3);
  std::vector<cv::Point2f> points;
  std::vector<cv::Point2f> motion;
  for (size_t i = 0; i < here.size(); ++i) {
    if (status[i]) {
      points.push_back(here[i]);
      motion.push_back(here[i] - there[i]);
    }
  }
  if (points.empty()) {
    return absl::FailedPreconditionError("no feature could be tracked between the frames");
  }
  DenseFlow flow;
  flow.width = width;
  flow.height = height;
  flow.tracked_features = static_cast<int>(points.size());
  flow.velocity.resize(static_cast<size_t>(width) * static_cast<size_t>(height));
  // Densify: inverse-squared-distance weights over the k nearest tracked features.
  constexpr size_t kNeighbours = 8;
  std::vector<std::pair<float, size_t>> nearest;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      nearest.clear();
      const cv::Point2f p(static_cast<float>(x) + 0.5f, static_cast<float>(y) + 0.5f);
      for (size_t i = 0; i < points.size(); ++i) {
        const cv::Point2f d = points[i] - p;
        nearest.emplace_back(d.x * d.x + d.y * d.y, i);
      }
      const size_t k = std::min(kNeighbours, nearest.size());
      std::partial_sort(nearest.begin(), nearest.begin() + static_cast<long>(k), nearest.end());
      double wx = 0, wy = 0, wsum = 0;
      for (size_t j = 0; j < k; ++j) {
        const double w = 1.0 / (1e-3 + nearest[j].first);
        wx += w * motion[nearest[j].second].x;
        wy += w * motion[nearest[j].second].y;
        wsum += w;
      }
      flow.velocity[static_cast<size_t>(y) * width + x] = {static_cast<float>(wx / wsum),
                                                           static_cast<float>(wy / wsum)};
    }
  }
  return flow;
}

}  // namespace rendernode::renderer
