// Scene bundles: a .zip holding scene.json and its assets, uploaded by a farm manager that has
// no shared storage with the node. Stored content-addressed under <state_dir>/bundles/<sha256>
// (the SHA-256 of the archive), so a re-upload of the same bytes is a no-op.
//
// The reader is strict (it is fed untrusted bytes): entry names must be relative paths without
// `..`, `.`, empty components, backslashes or drive letters; symlinks, devices and duplicate
// names are refused; sizes are counted as bytes are really inflated, so an archive that lies
// about them cannot exceed the limits. Extraction goes to a temporary directory renamed into
// place, so a failed upload leaves nothing behind.
#ifndef RENDERNODE_SERVER_BUNDLES_BUNDLE_STORE_H_
#define RENDERNODE_SERVER_BUNDLES_BUNDLE_STORE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <absl/status/statusor.h>

namespace rendernode::server {

struct BundleLimits {
  int64_t max_archive_bytes = int64_t{1} << 30;
  int64_t max_unpacked_bytes = int64_t{4} << 30;
  int max_files = 100000;
  // Beyond kRatioFreeBytes, an archive may inflate to at most this many times its size: real
  // scene assets (meshes, EXRs) compress 2-20x; a zip bomb compresses 1000x.
  int64_t max_ratio = 100;
  static constexpr int64_t kRatioFreeBytes = int64_t{64} << 20;
  // All stored bundles together; the least recently used ones no job needs are evicted to
  // make room for a new one. 0: no budget.
  int64_t max_total_bytes = int64_t{32} << 30;
};

struct BundleEntry {
  std::string name;  // relative path inside the bundle
  int64_t size = 0;  // declared uncompressed size
  bool directory = false;
};

// Lists and checks the entries of an archive without extracting anything. INVALID_ARGUMENT
// (naming the archive and entry) for a malformed archive or a forbidden entry,
// RESOURCE_EXHAUSTED beyond the limits (declared sizes).
absl::StatusOr<std::vector<BundleEntry>> InspectBundle(const std::string& archive,
                                                       const BundleLimits& limits);

// Extracts a checked archive into `dest` (which must not exist), through a temporary sibling.
// Errors as InspectBundle, plus RESOURCE_EXHAUSTED when inflated bytes exceed the limits or the
// disk is full, INTERNAL for other I/O errors. Nothing is left behind on error.
absl::Status ExtractBundle(const std::string& archive,
                           const std::string& dest,
                           const BundleLimits& limits);

struct BundleInfo {
  std::string id;          // SHA-256 of the archive, hex
  std::string directory;   // where it is unpacked
  std::string scene_path;  // <directory>/scene.json
  int64_t archive_bytes = 0;
  int files = 0;
  bool already_present = false;
};

class BundleStore {
 public:
  BundleStore(std::string root, BundleLimits limits);

  // One upload in progress: bytes are spooled to a temporary file and hashed as they arrive.
  // Extraction writes every file, then syncs the file system once (not once per file) before
  // the bundle is renamed into place.
  class Upload {
   public:
    ~Upload();
    Upload(const Upload&) = delete;
    Upload& operator=(const Upload&) = delete;
    // RESOURCE_EXHAUSTED once the archive exceeds the limit or the disk is full.
    absl::Status Append(std::string_view bytes);
    // Unpacks the archive (unless a bundle with its hash exists) and returns it. The archive
    // must hold scene.json at its top level (INVALID_ARGUMENT otherwise).
    absl::StatusOr<BundleInfo> Finish();

   private:
    friend class BundleStore;
    explicit Upload(BundleStore& store);
    struct State;
    BundleStore& store_;
    std::unique_ptr<State> state_;
  };

  // `in_use` tells whether a queued or running job still needs a bundle (those are never
  // evicted); null: every bundle is in use.
  absl::StatusOr<std::unique_ptr<Upload>> Begin(
      std::function<bool(const std::string& id)> in_use = nullptr);
  // The scene of a stored, validated bundle: INVALID_ARGUMENT for a malformed id, NOT_FOUND if
  // unknown or never validated (an upload whose validation was interrupted is not usable).
  absl::StatusOr<BundleInfo> Find(const std::string& id) const;
  // Records that the bundle's scene loaded: from now on Find returns it. Durable on return.
  absl::Status MarkValidated(const std::string& id);
  // Deletes a bundle (used when its scene turns out to be invalid).
  void Remove(const std::string& id);
  // At start-up: deletes bundles whose validation never finished. Returns how many.
  int RemoveUnvalidated();
  // Bytes of the stored bundles.
  int64_t StoredBytes() const;
  const std::string& root() const { return root_; }
  const BundleLimits& limits() const { return limits_; }

 private:
  // "<root>/<id>.validated": present once the bundle's scene loaded.
  std::string MarkerPath(const std::string& id) const;
  // Evicts the least recently used bundles `in_use` does not claim until `bytes` more fit the
  // budget; RESOURCE_EXHAUSTED if they cannot.
  absl::Status MakeRoom(int64_t bytes, const std::function<bool(const std::string&)>& in_use);

  const std::string root_;
  const BundleLimits limits_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_BUNDLES_BUNDLE_STORE_H_
