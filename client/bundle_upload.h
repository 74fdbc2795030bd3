// `rendernode upload`: sends a scene bundle to a node (UploadScene).
#ifndef RENDERNODE_CLIENT_BUNDLE_UPLOAD_H_
#define RENDERNODE_CLIENT_BUNDLE_UPLOAD_H_

#include <string>

#include "client/cli.h"

namespace rendernode::client {

// Uploads `path`: a .zip with scene.json at its top level, or a directory holding scene.json
// (zipped on the fly; symlinked files are stored as the files they point to). Prints the bundle
// id; returns an exit code.
int UploadBundle(const std::string& path, const GlobalOptions& options);

}  // namespace rendernode::client

#endif  // RENDERNODE_CLIENT_BUNDLE_UPLOAD_H_
