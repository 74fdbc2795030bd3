// The node's one scheme for writing files atomically. A file is written under a temporary name
// beside its final name and renamed over it once complete, so no reader ever sees half a file
// and a crash leaves only temporaries, which SweepTemporaries recognises and removes:
//
//   <dir>/.<final name>.tmp-<pid>-<serial><final extension>
//   e.g. renders/.shot.0001.exr.tmp-4711-3.exr
//
// The leading dot hides it from listings of outputs; the final extension comes last because
// image writers choose the file format by it. Thread-safe.
#ifndef RENDERNODE_COMMON_TEMP_FILE_H_
#define RENDERNODE_COMMON_TEMP_FILE_H_

#include <string>
#include <string_view>

#include <absl/status/status.h>

namespace rendernode {

// A fresh temporary path for writing `final_path` (unique within this process and host).
std::string TemporaryPathFor(const std::string& final_path);

// Which names a sweep may take for temporaries.
enum class SweepScope {
  kShared,    // the directory may hold anything (outputs): only dot-files of the scheme
  kNodeOnly,  // every name in it is the node's own (caches): also "<name>.tmp-<pid>..."
};

// Whether `file_name` (no directory) is a temporary of this scheme, or of the node's earlier
// ones (".<stem>.tmp<pid>.<ext>", "<name>.ckpt.tmp<pid>", and in node-only directories
// "<name>.tmp-<pid>..."), whose final name starts with `prefix` (any, for an empty prefix).
bool IsTemporaryName(std::string_view file_name,
                     std::string_view prefix = "",
                     SweepScope scope = SweepScope::kShared);

// Removes the temporaries directly in `dir` whose final names start with `prefix`, left by a
// process that died while writing. Only for directories no other live process writes to.
// Returns how many were removed; a missing directory has none.
int SweepTemporaries(const std::string& dir,
                     std::string_view prefix = "",
                     SweepScope scope = SweepScope::kShared);

// Renames `temporary` over `final_path` (atomic within one file system); on failure removes
// the temporary and returns UNAVAILABLE naming both.
absl::Status CommitTemporary(const std::string& temporary, const std::string& final_path);

}  // namespace rendernode

#endif  // RENDERNODE_COMMON_TEMP_FILE_H_
