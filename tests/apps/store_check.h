// Helpers for the reliability tests (crash recovery, disk full, bad inputs): child
// processes of the strata binary (STRATA_BIN) with limits, and checks of a store against a
// reference store made by an uninterrupted run.
#pragma once

#include <fcntl.h>
#include <gtest/gtest.h>
#include <linux/capability.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "run_strata.h"
#include "strata/mapping/leaf_codec.h"
#include "strata/mapping/store.h"

namespace strata::testing {

namespace fs = std::filesystem;

struct SpawnOptions {
  std::string output = "/dev/null";  ///< stdout and stderr go to this file
  int64_t max_file_bytes = -1;       ///< RLIMIT_FSIZE (a "full disk"), -1 = none
  bool drop_dac = false;             ///< no CAP_DAC_OVERRIDE & co: file modes bind root too
};

/// Starts `strata ARGS` (or `argv[0]` itself if it is an absolute path) as a child.
inline pid_t Spawn(const std::vector<std::string>& args, const SpawnOptions& o = {}) {
  std::vector<char*> argv;  // before fork: the child of a threaded process must not allocate
  const bool other = !args.empty() && args[0].starts_with("/");
  if (!other) argv.push_back(const_cast<char*>(STRATA_BIN));
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid != 0) return pid;
  const int fd = ::open(o.output.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0 || dup2(fd, 1) < 0 || dup2(fd, 2) < 0) _exit(126);
  signal(SIGXFSZ, SIG_DFL);  // what a shell gives: strata itself must cope
  if (o.max_file_bytes >= 0) {
    const rlimit r{static_cast<rlim_t>(o.max_file_bytes), static_cast<rlim_t>(o.max_file_bytes)};
    if (setrlimit(RLIMIT_FSIZE, &r) != 0) _exit(125);
  }
  if (o.drop_dac) {
    for (int cap : {CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, CAP_FOWNER})
      if (prctl(PR_CAPBSET_DROP, cap, 0, 0, 0) != 0 && geteuid() == 0) _exit(124);
  }
  execv(argv[0], argv.data());
  _exit(127);
}

struct Exit {
  int code = -1;   ///< exit status, -1 if killed
  int signal = 0;  ///< the signal that killed it
};

inline Exit Wait(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  if (WIFEXITED(status)) return {WEXITSTATUS(status), 0};
  return {-1, WIFSIGNALED(status) ? WTERMSIG(status) : 0};
}

/// A fresh, empty directory for one test: /tmp/strata-NAME-PID.
inline fs::path TempDir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("strata-" + name + "-" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

/// A fixture with a fresh directory for each test (TempDir of the suite's and the test's
/// names), removed after it.
class PerTestDir : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = TempDir(std::string(info->test_suite_name()) + "-" + info->name());
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

inline std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// Polls `ready` every 10 ms while the child runs; once it holds, waits `extra` and SIGKILLs
/// the child, then calls `after_kill` (e.g. to record what the store holds: exactly what the
/// kill left, where a look before the kill could miss a version committed in between).
/// @return true if the child was killed mid-run (and `after_kill` called), false if it ended
/// first.
inline bool KillWhen(pid_t pid, const std::function<bool()>& ready, std::chrono::milliseconds extra,
                     const std::function<void()>& after_kill = nullptr,
                     std::chrono::seconds timeout = std::chrono::seconds(120)) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  int status = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    if (waitpid(pid, &status, WNOHANG) == pid) return false;
    if (ready()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::this_thread::sleep_for(extra);
  if (waitpid(pid, &status, WNOHANG) == pid) return false;
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  if (!WIFSIGNALED(status) || WTERMSIG(status) != SIGKILL) return false;
  if (after_kill) after_kill();
  return true;
}

/// `args` as one command line for Strata() (arguments without spaces).
inline std::string CommandLine(const std::vector<std::string>& args) {
  std::string line;
  for (const auto& a : args) line += (line.empty() ? "" : " ") + a;
  return line;
}

/// The versions of a store (read-only), none if there is no store (yet).
inline std::vector<mapping::VersionRecord> StoreVersions(const std::string& store) {
  if (!fs::exists(fs::path(store) / "store.sqlite")) return {};
  auto s = mapping::OpenSqliteStore(store, mapping::OpenMode::kRead);
  if (!s.ok()) return {};
  auto v = (*s)->Versions();
  return v.ok() ? *v : std::vector<mapping::VersionRecord>{};
}

/// Every leaf of the grid as it was after `version`, encoded (bit-exact).
inline std::vector<std::string> GridAt(const std::string& store, int64_t version) {
  auto s = mapping::OpenSqliteStore(store, mapping::OpenMode::kRead);
  if (!s.ok()) {
    ADD_FAILURE() << store << ": " << s.error().message;
    return {};
  }
  mapping::TsdfVolume volume((*s)->site().tsdf);
  if (auto r = (*s)->Reconstruct(version, volume); !r) {
    ADD_FAILURE() << store << " version " << version << ": " << r.error().message;
    return {};
  }
  return mapping::EncodeLeaves(volume, volume.AllLeaves());
}

/// What a version holds, without the commit time (which the hash covers, so two runs of
/// the same ingest differ in `hash` but not here): delta, tiles, data times and counts.
inline std::string Content(const mapping::VersionRecord& v) {
  std::ostringstream s;
  s.precision(17);
  s << "id=" << v.id << " parent=" << v.parent << " delta=" << mapping::ToHex(v.delta_hash)
    << " tiles=" << mapping::ToHex(v.tiles_hash) << " t=[" << v.data_t0_s << ", " << v.data_t1_s
    << "] pings=" << v.pings << " points=" << v.points << " rejected=" << v.rejected
    << " leaves=" << v.leaves << " log=" << v.log_sha256;
  return s.str();
}

/// A reference store (an uninterrupted run) with its versions and, on demand, its grids.
class Reference {
 public:
  explicit Reference(std::string store)
      : store_(std::move(store)), versions_(StoreVersions(store_)) {}
  const std::vector<mapping::VersionRecord>& versions() const { return versions_; }
  const std::vector<std::string>& Grid(int64_t id) {
    auto it = grids_.find(id);
    if (it == grids_.end()) it = grids_.emplace(id, GridAt(store_, id)).first;
    return it->second;
  }

  /// Checks `store`: every version has the content of the reference's version of the same
  /// id and (if `grids`) the same reconstructed grid, bit for bit; `complete`: all of them.
  void Check(const std::string& store, bool complete, bool grids, const std::string& where) {
    const auto got = StoreVersions(store);
    ASSERT_LE(got.size(), versions_.size()) << where << ": more versions than the reference";
    if (complete) {
      EXPECT_EQ(got.size(), versions_.size()) << where;
    }
    for (size_t i = 0; i < got.size(); ++i) {
      EXPECT_EQ(Content(got[i]), Content(versions_[i])) << where;
      if (grids) {
        EXPECT_TRUE(GridAt(store, got[i].id) == Grid(got[i].id)) << where << " v" << got[i].id;
      }
    }
    if (complete && !grids && !got.empty()) {
      EXPECT_TRUE(GridAt(store, got.back().id) == Grid(got.back().id)) << where << ": final grid";
    }
  }

 private:
  std::string store_;
  std::vector<mapping::VersionRecord> versions_;
  std::map<int64_t, std::vector<std::string>> grids_;
};

/// Each version of `before` is in `after` unchanged: same id, hash and signature.
inline void ExpectStillThere(const std::vector<mapping::VersionRecord>& before,
                             const std::string& store, const std::string& where) {
  const auto after = StoreVersions(store);
  ASSERT_GE(after.size(), before.size()) << where << ": committed versions were lost";
  for (size_t i = 0; i < before.size(); ++i) {
    EXPECT_EQ(after[i].id, before[i].id) << where;
    EXPECT_EQ(mapping::ToHex(after[i].hash), mapping::ToHex(before[i].hash)) << where;
    EXPECT_EQ(after[i].signature, before[i].signature) << where;
  }
}

using VersionList = std::vector<mapping::VersionRecord>;

/// Runs `strata ingest LOG --store STORE ARGS` into fresh stores `PREFIX-0`, `PREFIX-1`, ...
/// (each made by `prepare`), SIGKILLs it once `kill_at` versions are in, until the
/// versions it left pass `landed` (five tries); then resumes it with the same arguments,
/// checks that every version committed before the kill is still there and calls
/// `check(store, seen)`. Returns whether a kill landed.
inline bool KillAndResume(
    const std::string& prefix, const std::string& log, const std::vector<std::string>& args,
    size_t kill_at, const std::function<void(const std::string&)>& prepare,
    const std::function<bool(const VersionList&)>& landed,
    const std::function<void(const std::string&, const VersionList&)>& check) {
  for (int attempt = 0; attempt < 5; ++attempt) {
    const std::string store = prefix + "-" + std::to_string(attempt);
    prepare(store);
    std::vector<std::string> cmd = {"ingest", log, "--store", store};
    cmd.insert(cmd.end(), args.begin(), args.end());
    VersionList seen;
    const pid_t pid = Spawn(cmd);
    KillWhen(
        pid, [&] { return StoreVersions(store).size() >= kill_at; }, std::chrono::milliseconds(0),
        [&] { seen = StoreVersions(store); });
    if (!landed(seen)) continue;  // the kill missed the window: try again
    const auto again = Strata(CommandLine(cmd));
    EXPECT_EQ(again.exit_code, 0) << again.out;
    if (again.exit_code != 0) return true;  // a kill landed; the resume failed
    ExpectStillThere(seen, store, "resumed");
    check(store, seen);
    return true;
  }
  return false;
}

/// A directory that the test processes of one build share (ctest runs every test in a
/// process of its own): made once by `make`, under a lock, and made again when the strata
/// binary changes. Tests copy what they modify.
inline fs::path SharedDir(const std::string& name,
                          const std::function<void(const fs::path&)>& make) {
  const auto stamp = fs::last_write_time(STRATA_BIN).time_since_epoch().count();
  const fs::path root = fs::path(STRATA_TEST_CACHE_DIR);
  const fs::path dir = root / (name + "-" + std::to_string(stamp));
  fs::create_directories(root);
  const int fd = ::open((root / (name + ".lock")).c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  flock(fd, LOCK_EX);
  if (!fs::exists(dir / "ready")) {
    for (const auto& e : fs::directory_iterator(root)) {
      if (e.is_directory() && e.path().filename().string().starts_with(name + "-"))
        fs::remove_all(e.path());
    }
    fs::create_directories(dir);
    make(dir);
    if (!::testing::Test::HasFatalFailure()) std::ofstream(dir / "ready") << "ok\n";
  }
  flock(fd, LOCK_UN);
  ::close(fd);
  return dir;
}

/// The `small` survey (40 s) and its true trajectory, shared.
inline fs::path SmallSurvey() {
  return SharedDir("small-survey",
                   [](const fs::path& d) {
                     const auto r = Strata("simulate --scenario small --duration 40 --out " +
                                           (d / "sim").string());
                     ASSERT_EQ(r.exit_code, 0) << r.out;
                   }) /
         "sim";
}
inline std::string SmallLog() { return (SmallSurvey() / "survey.slog").string(); }
inline std::string SmallPoses() { return (SmallSurvey() / "truth/trajectory.tum").string(); }
/// `strata ingest` of the small survey with --poses and a version every 2 s, uninterrupted.
inline std::string SmallReference() {
  return (SharedDir("small-reference",
                    [](const fs::path& d) {
                      const auto r =
                          Strata("ingest " + SmallLog() + " --store " + (d / "store").string() +
                                 " --poses " + SmallPoses() + " --version-every 2");
                      ASSERT_EQ(r.exit_code, 0) << r.out;
                    }) /
          "store")
      .string();
}

/// `strata ingest` of the small survey with --poses, one version; DIR/store and what the
/// command printed, DIR/out.txt.
inline fs::path SmallOneVersion() {
  return SharedDir("small-one-version", [](const fs::path& d) {
    const auto r = Strata("ingest " + SmallLog() + " --store " + (d / "store").string() +
                          " --poses " + SmallPoses());
    ASSERT_EQ(r.exit_code, 0) << r.out;
    std::ofstream(d / "out.txt") << r.out;
  });
}

/// A second survey of the same site (seed 2, 40 s), shared; no poses (it is localized).
inline std::string SmallLogB() {
  return (SharedDir("small-survey-b",
                    [](const fs::path& d) {
                      const auto r =
                          Strata("simulate --scenario small --duration 40 --seed 2 --base " +
                                 SmallSurvey().string() + " --out " + (d / "sim").string());
                      ASSERT_EQ(r.exit_code, 0) << r.out;
                    }) /
          "sim/survey.slog")
      .string();
}
/// The small survey ingested with a version every 10 s (4 versions), shared.
inline std::string BaseStore() {
  return (SharedDir("small-base",
                    [](const fs::path& d) {
                      const auto r =
                          Strata("ingest " + SmallLog() + " --store " + (d / "store").string() +
                                 " --poses " + SmallPoses() + " --version-every 10");
                      ASSERT_EQ(r.exit_code, 0) << r.out;
                    }) /
          "store")
      .string();
}

/// A private copy of a store directory.
inline void CopyStore(const std::string& from, const std::string& to) {
  fs::remove_all(to);
  fs::copy(from, to, fs::copy_options::recursive);
}

}  // namespace strata::testing
