// Scene bundles: a .zip holding scene.json and its assets, uploaded by a farm manager that has
// no shared storage with the node. Stored content-addressed under <state_dir>/bundles/<sha256>
// (the SHA-256 of the archive), so a re-upload of the same bytes is a no-op.
//
// The reader is strict (it is fed untrusted bytes): entry names must be relative paths without
// `..`, `.`, empty components, backslashes or drive letters; symlinks, devices and duplicate
// names are refused; sizes are counted as bytes are really inflated, so an archive that lies
// about them cannot exceed the limits. Extraction goes to a temporary directory renamed into
// place, so a failed upload leaves nothing behind.
#ifndef RENDERNODE_SERVER_BUNDLE_STORE_H_
#define RENDERNODE_SERVER_BUNDLE_STORE_H_

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <absl/status/statusor.h>

namespace rendernode::server {

struct BundleLimits {
  int64_t max_archive_bytes = int64_t{4} << 30;
  int64_t max_unpacked_bytes = int64_t{16} << 30;
  int max_files = 100000;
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

  absl::StatusOr<std::unique_ptr<Upload>> Begin();
  // The scene of a stored bundle: INVALID_ARGUMENT for a malformed id, NOT_FOUND if unknown.
  absl::StatusOr<BundleInfo> Find(const std::string& id) const;
  // Deletes a bundle (used when its scene turns out to be invalid).
  void Remove(const std::string& id);
  const std::string& root() const { return root_; }
  const BundleLimits& limits() const { return limits_; }

 private:
  const std::string root_;
  const BundleLimits limits_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_BUNDLE_STORE_H_
