#include "kappa/framework/atomic_file.h"

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace kappa {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

std::string Contents(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

void Put(const fs::path& path, const std::string& text) { std::ofstream(path, std::ios::binary) << text; }

// A fresh folder under `base`, removed with what is in it when the test ends.
class Scratch {
 public:
  explicit Scratch(const fs::path& base = fs::temp_directory_path()) {
    std::string pattern = (base / "kappa_atomic_XXXXXX").string();
    if (::mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed under " + base.string());
    path_ = pattern;
  }
  ~Scratch() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& name) const { return path_ / name; }

 private:
  fs::path path_;
};

unsigned Mode(const fs::path& path) {
  struct stat s {};
  ::stat(path.c_str(), &s);
  return s.st_mode & 07777;
}

// Nothing but `expected` is left in `dir`: no temporary beside the files.
void ExpectOnly(const fs::path& dir, std::initializer_list<const char*> expected) {
  size_t count = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    ++count;
    EXPECT_THAT(entry.path().filename().string(), ::testing::Not(HasSubstr(".tmp."))) << "a temporary was left";
  }
  EXPECT_EQ(count, expected.size());
  for (const char* name : expected) EXPECT_TRUE(fs::exists(fs::symlink_status(dir / name))) << name;
}

TEST(MoveFileAtomicallyTest, RenamesAFileIntoPlaceAndKeepsTheReplacedFilesMode) {
  const Scratch dir;
  Put(dir / "new", "new contents");
  Put(dir / "old", "old");
  fs::permissions(dir / "old", fs::perms::owner_read | fs::perms::owner_write);
  MoveFileAtomically((dir / "new").string(), (dir / "old").string());
  EXPECT_EQ(Contents(dir / "old"), "new contents");
  EXPECT_EQ(Mode(dir / "old"), 0600u);
  EXPECT_FALSE(fs::exists(dir / "new"));
  // Into a name that does not exist yet.
  Put(dir / "a", "A");
  MoveFileAtomically((dir / "a").string(), (dir / "b").string());
  EXPECT_EQ(Contents(dir / "b"), "A");
  ExpectOnly(dir.path(), {"old", "b"});
}

// A link at the target is followed, as WriteFileAtomically follows one: the file it names is replaced, or
// created for a dangling link, and the link stays (a rename replaced the link with the file).
TEST(MoveFileAtomicallyTest, FollowsLinksAndKeepsThem) {
  const Scratch dir;
  fs::create_directories(dir / "elsewhere");
  Put(dir / "elsewhere" / "figure", "old figure");
  fs::create_symlink("elsewhere/figure", dir / "link");
  fs::create_symlink("link", dir / "link_to_link");
  Put(dir / "staged", "new figure");
  MoveFileAtomically((dir / "staged").string(), (dir / "link_to_link").string());
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status(dir / "link_to_link")));
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status(dir / "link")));
  EXPECT_EQ(Contents(dir / "elsewhere" / "figure"), "new figure");
  // Dangling: the file it names is created.
  fs::create_symlink(dir / "elsewhere" / "later", dir / "dangling");
  Put(dir / "staged", "later");
  MoveFileAtomically((dir / "staged").string(), (dir / "dangling").string());
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status(dir / "dangling")));
  EXPECT_EQ(Contents(dir / "elsewhere" / "later"), "later");
  ExpectOnly(dir.path(), {"elsewhere", "link", "link_to_link", "dangling"});
  ExpectOnly(dir / "elsewhere", {"figure", "later"});
}

// A link into another filesystem cannot be renamed into: the file is copied next to the target, renamed
// there, and the source removed (an empty file too, which a stream copy refused).
TEST(MoveFileAtomicallyTest, CopiesAcrossFilesystems) {
  struct stat tmp {}, shm {};
  if (::stat("/dev/shm", &shm) != 0 || !S_ISDIR(shm.st_mode) || ::access("/dev/shm", W_OK) != 0 ||
      ::stat(fs::temp_directory_path().c_str(), &tmp) != 0 || tmp.st_dev == shm.st_dev) {
    GTEST_SKIP() << "needs a writable /dev/shm on another filesystem than " << fs::temp_directory_path();
  }
  const Scratch dir, other("/dev/shm");
  Put(other / "target", "old");
  fs::permissions(other / "target", fs::perms::owner_read | fs::perms::owner_write);
  fs::create_symlink(other / "target", dir / "link");
  Put(dir / "staged", "across");
  MoveFileAtomically((dir / "staged").string(), (dir / "link").string());
  EXPECT_EQ(Contents(other / "target"), "across");
  EXPECT_EQ(Mode(other / "target"), 0600u);
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status(dir / "link")));
  Put(dir / "empty", "");
  fs::create_symlink(other / "empty_target", dir / "empty_link");
  MoveFileAtomically((dir / "empty").string(), (dir / "empty_link").string());
  EXPECT_TRUE(fs::is_regular_file(other / "empty_target"));
  EXPECT_EQ(fs::file_size(other / "empty_target"), 0u);
  ExpectOnly(dir.path(), {"link", "empty_link"});
  ExpectOnly(other.path(), {"target", "empty_target"});
}

// What cannot be moved is refused with both paths named, and the source stays where it was.
TEST(MoveFileAtomicallyTest, RefusesFoldersPipesAndMissingSources) {
  const Scratch dir;
  Put(dir / "staged", "x");
  fs::create_directories(dir / "folder");
  EXPECT_THAT([&] { MoveFileAtomically((dir / "staged").string(), (dir / "folder").string()); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr((dir / "folder").string()), HasSubstr("it is a folder"))));
  ASSERT_EQ(::mkfifo((dir / "pipe").c_str(), 0600), 0);
  EXPECT_THAT([&] { MoveFileAtomically((dir / "staged").string(), (dir / "pipe").string()); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr((dir / "staged").string()),
                                                      HasSubstr((dir / "pipe").string()), HasSubstr("not a regular file"))));
  EXPECT_EQ(fs::status(dir / "pipe").type(), fs::file_type::fifo);
  EXPECT_EQ(Contents(dir / "staged"), "x");
  EXPECT_THAT([&] { MoveFileAtomically((dir / "missing").string(), (dir / "b").string()); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr((dir / "missing").string()),
                                                      HasSubstr("No such file or directory"))));
  EXPECT_THAT([&] { MoveFileAtomically((dir / "folder").string(), (dir / "b").string()); },
              ThrowsMessage<std::runtime_error>(HasSubstr("it is not a regular file")));
  // Into a folder that does not exist: the rename's reason, and the source kept.
  EXPECT_THAT([&] { MoveFileAtomically((dir / "staged").string(), (dir / "no" / "such").string()); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr((dir / "no" / "such").string()),
                                                      HasSubstr("No such file or directory"))));
  EXPECT_EQ(Contents(dir / "staged"), "x");
  ExpectOnly(dir.path(), {"staged", "folder", "pipe"});
}

TEST(WriteFileAtomicallyTest, WritesWholeFilesAndLeavesNoTemporary) {
  const Scratch dir;
  WriteFileAtomically((dir / "f").string(), [](std::ostream& out) { out << "first"; });
  WriteFileAtomically((dir / "f").string(), [](std::ostream& out) { out << "second"; });
  EXPECT_EQ(Contents(dir / "f"), "second");
  // A writer that throws leaves the old file as it was.
  EXPECT_THROW(WriteFileAtomically((dir / "f").string(),
                                   [](std::ostream& out) {
                                     out << "half";
                                     throw std::runtime_error("interrupted");
                                   }),
               std::runtime_error);
  EXPECT_EQ(Contents(dir / "f"), "second");
  ExpectOnly(dir.path(), {"f"});
}

}  // namespace
}  // namespace kappa
