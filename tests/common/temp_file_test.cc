// The one temporary-file scheme: names, commit, and what a sweep removes and keeps.
#include "common/temp_file.h"

#include <filesystem>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/test_util.h"

namespace rendernode {
namespace {

namespace fs = std::filesystem;
using ::testing::EndsWith;
using ::testing::StartsWith;

void Touch(const std::string& path, const std::string& text = "x") {
  std::ofstream(path) << text;
}

TEST(TempFileTest, TemporariesAreHiddenBesideTheirFileAndKeepItsExtension) {
  const std::string a = TemporaryPathFor("/renders/shot.0001.exr");
  const std::string b = TemporaryPathFor("/renders/shot.0001.exr");
  EXPECT_NE(a, b);
  EXPECT_EQ(fs::path(a).parent_path(), "/renders");
  EXPECT_THAT(fs::path(a).filename().string(), StartsWith(".shot.0001.exr.tmp-"));
  EXPECT_THAT(a, EndsWith(".exr"));
  EXPECT_TRUE(IsTemporaryName(fs::path(a).filename().string()));
  EXPECT_TRUE(IsTemporaryName(fs::path(a).filename().string(), "shot.0001."));
  EXPECT_FALSE(IsTemporaryName(fs::path(a).filename().string(), "shot.0002."));
}

TEST(TempFileTest, ASweepRemovesTemporariesOnlyAndHonoursThePrefix) {
  testing::TempDir dir;
  const std::string final_file = dir.File("shot.0001.exr");
  Touch(final_file);
  Touch(dir.File("a.tmp-1.0001.exr"));  // a real output of a scene named "a.tmp-1"
  Touch(TemporaryPathFor(final_file));
  Touch(TemporaryPathFor(dir.File("other.0001.exr")));
  Touch(dir.File(".shot.0001.tmp4242.png"));  // an earlier scheme of image writes
  Touch(dir.File("job.3.ckpt.tmp4242"));      // an earlier scheme of checkpoints
  EXPECT_EQ(SweepTemporaries(dir.path(), "shot.0001."), 2);
  EXPECT_EQ(SweepTemporaries(dir.path()), 2);
  EXPECT_TRUE(fs::exists(final_file));
  EXPECT_TRUE(fs::exists(dir.File("a.tmp-1.0001.exr")));
  EXPECT_EQ(SweepTemporaries(dir.File("missing")), 0);

  // Where every name is the node's own, the caches' earlier "<name>.tmp-<pid>" goes too.
  Touch(dir.File("ab12-auto.exr.tmp-77-0.exr"));
  EXPECT_EQ(SweepTemporaries(dir.path()), 0);
  EXPECT_EQ(SweepTemporaries(dir.path(), "", SweepScope::kNodeOnly), 2);  // and "a.tmp-1..."
  EXPECT_TRUE(fs::exists(final_file));
}

TEST(TempFileTest, CommitReplacesTheFileOrRemovesTheTemporary) {
  testing::TempDir dir;
  const std::string target = dir.File("out.txt");
  Touch(target, "old");
  const std::string temp = TemporaryPathFor(target);
  Touch(temp, "new");
  ASSERT_TRUE(CommitTemporary(temp, target).ok());
  std::ifstream in(target);
  std::string text;
  in >> text;
  EXPECT_EQ(text, "new");
  EXPECT_FALSE(fs::exists(temp));

  const std::string orphan = TemporaryPathFor(target);
  Touch(orphan);
  const absl::Status s = CommitTemporary(orphan, dir.File("no/such/dir/out.txt"));
  EXPECT_TRUE(absl::IsUnavailable(s)) << s;
  EXPECT_FALSE(fs::exists(orphan));
}

}  // namespace
}  // namespace rendernode
