// Builds zip archives for tests, including ones no well-behaved tool would write.
#ifndef RENDERNODE_TESTS_ZIP_WRITER_H_
#define RENDERNODE_TESTS_ZIP_WRITER_H_

#include <zip.h>

#include <string>
#include <vector>

#include <sys/stat.h>

namespace rendernode::testing {

struct ZipEntry {
  std::string name;
  std::string data;
  bool symlink = false;  // mark the entry as a Unix symbolic link to `data`
};

// Writes `entries` to `path`; false if libzip refused.
inline bool WriteZip(const std::string& path, const std::vector<ZipEntry>& entries) {
  int error = 0;
  zip_t* z = zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &error);
  if (z == nullptr) {
    return false;
  }
  for (const ZipEntry& e : entries) {
    zip_source_t* src = zip_source_buffer(z, e.data.data(), e.data.size(), 0);
    const zip_int64_t index = zip_file_add(z, e.name.c_str(), src, ZIP_FL_ENC_UTF_8);
    if (index < 0) {
      zip_source_free(src);
      zip_discard(z);
      return false;
    }
    if (e.symlink) {
      zip_file_set_external_attributes(z, static_cast<zip_uint64_t>(index), 0, ZIP_OPSYS_UNIX,
                                       static_cast<zip_uint32_t>(S_IFLNK | 0777) << 16);
    }
  }
  return zip_close(z) == 0;
}

}  // namespace rendernode::testing

#endif  // RENDERNODE_TESTS_ZIP_WRITER_H_
