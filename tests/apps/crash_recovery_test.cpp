// Crash recovery: `strata ingest` and `strata serve` (an ingest POST) killed with SIGKILL
// at random points. After each kill the store verifies, every version that was committed
// before the kill is still there and bit-identical (same hash and signature, and the same
// content and reconstructed grid as the uninterrupted reference run's version of that
// id), and ingesting the log again completes the job without duplicating versions.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "store_check.h"

namespace {

namespace fs = std::filesystem;
using namespace strata::testing;
using strata::mapping::VersionRecord;

TEST(CrashRecovery, KillDuringIngestKeepsEveryCommittedVersionBitIdentical) {
  const std::string log = SmallLog(), poses = SmallPoses();
  Reference ref(SmallReference());
  ASSERT_GE(ref.versions().size(), 10u);
  const fs::path dir = TempDir("kill-ingest");
  std::mt19937 rng(11);
  int mid_run_with_versions = 0;
  for (int trial = 0; trial < 4; ++trial) {
    const std::string store = (dir / ("store-" + std::to_string(trial))).string();
    // Trial 0 is killed at once (reading the log, creating the store); the others at a
    // random moment after a random number of committed versions.
    const size_t after_versions = trial == 0 ? 0 : 1 + rng() % 8;
    const auto delay = std::chrono::milliseconds(trial == 0 ? 30 + rng() % 100 : rng() % 300);
    std::vector<VersionRecord> seen;  // what the store held once killed
    const pid_t pid =
        Spawn({"ingest", log, "--store", store, "--poses", poses, "--version-every", "2"});
    const bool killed = KillWhen(
        pid, [&] { return StoreVersions(store).size() >= after_versions; }, delay,
        [&] { seen = StoreVersions(store); });
    const std::string where = "trial " + std::to_string(trial) + " (killed " +
                              std::to_string(delay.count()) + " ms after version " +
                              std::to_string(after_versions) + ", " + std::to_string(seen.size()) +
                              " committed)";
    if (killed && !seen.empty()) ++mid_run_with_versions;
    if (fs::exists(fs::path(store) / "store.sqlite")) {
      const auto v = Strata("verify --store " + store);
      EXPECT_EQ(v.exit_code, 0) << where << ": " << v.out;
      ExpectStillThere(seen, store, where);
      ref.Check(store, /*complete=*/false, /*grids=*/true, where);
    } else {
      EXPECT_TRUE(seen.empty()) << where;
    }
    // Again: the job completes (the writer lock of the dead process is gone), into the
    // versions of an uninterrupted run, and those committed before stay as they were.
    const auto again =
        Strata("ingest " + log + " --store " + store + " --poses " + poses + " --version-every 2");
    ASSERT_EQ(again.exit_code, 0) << where << ": " << again.out;
    ExpectStillThere(seen, store, where);
    ref.Check(store, /*complete=*/true, /*grids=*/false, where + ", ingested again");
    EXPECT_EQ(Strata("verify --store " + store).exit_code, 0) << where;
    // And once more: nothing to do (idempotent by log hash).
    const auto third = Strata("ingest " + log + " --store " + store + " --poses " + poses);
    EXPECT_EQ(third.exit_code, 0) << third.out;
    EXPECT_NE(third.out.find("already in the store"), std::string::npos) << third.out;
    EXPECT_EQ(StoreVersions(store).size(), ref.versions().size()) << where;
  }
  EXPECT_GT(mid_run_with_versions, 0) << "no kill landed mid-ingest; adjust the delays";
  fs::remove_all(dir);
}

TEST(CrashRecovery, WhatAnInterruptedStoreCreationLeftIsNoObstacle) {
  // The states a kill during the creation of a store can leave (creation writes the site
  // key, then the database under a temporary name, then renames it into place).
  const std::string log = SmallLog(), poses = SmallPoses();
  Reference ref((SmallOneVersion() / "store").string());
  const fs::path dir = TempDir("kill-create");
  const std::string pem = Slurp(fs::path(SmallReference()) / "site.key");
  for (int state = 0; state < 3; ++state) {
    const fs::path store = dir / ("store-" + std::to_string(state));
    fs::create_directories(store);
    if (state >= 1) std::ofstream(store / "site.key") << pem;  // key written
    if (state == 1) std::ofstream(store / "store.sqlite.creating") << "SQLite format 3";
    if (state == 2) std::ofstream(store / "site.key") << pem.substr(0, 40);  // key cut short
    const auto r = Strata("ingest " + log + " --store " + store.string() + " --poses " + poses);
    ASSERT_EQ(r.exit_code, 0) << "state " << state << ": " << r.out;
    ref.Check(store.string(), /*complete=*/true, /*grids=*/false, "state " + std::to_string(state));
    EXPECT_EQ(Strata("verify --store " + store.string()).exit_code, 0);
    EXPECT_FALSE(fs::exists(store / "store.sqlite.creating"));
    // A whole key that signed nothing is kept (it may have been published already).
    if (state == 1) {
      EXPECT_EQ(Slurp(store / "site.key"), pem);
    }
  }
  fs::remove_all(dir);
}

// ---------------------------------------------------------------- the server

/// `strata serve` as a child: its port from its first line of output.
struct ServerProcess {
  pid_t pid = -1;
  int port = 0;
  ServerProcess(const std::string& store, const std::string& tokens, const fs::path& out) {
    fs::remove(out);  // not an earlier server's line
    pid = Spawn({"serve", "--store", store, "--bind", "127.0.0.1:0", "--auth", tokens},
                {.output = out.string()});
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (std::chrono::steady_clock::now() < deadline) {
      const std::string text = Slurp(out);
      const auto at = text.find("http://127.0.0.1:");
      if (at != std::string::npos && text.find('/', at + 17) != std::string::npos) {
        port = std::stoi(text.substr(at + 17));
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ADD_FAILURE() << "the server did not start: " << Slurp(out);
  }
  /// SIGTERM: a graceful stop.
  Exit Stop() {
    kill(pid, SIGTERM);
    return Wait(pid);
  }
};

/// POST /api/v1/ingest with curl as a child; its HTTP status ("000" if the connection
/// broke) goes to `code`, the body to `body`.
pid_t PostLog(int port, const std::string& token, const std::string& log, const fs::path& code,
              const fs::path& body) {
  fs::remove(code);
  fs::remove(body);
  return Spawn({"/usr/bin/curl", "-s", "-o", body.string(), "-w", "%{http_code}", "-H",
                "Authorization: Bearer " + token, "--data-binary", "@" + log,
                "http://127.0.0.1:" + std::to_string(port) + "/api/v1/ingest"},
               {.output = code.string()});
}

TEST(CrashRecovery, ServerKilledDuringAnIngestPostKeepsEveryCommittedVersion) {
  if (!fs::exists("/usr/bin/curl")) GTEST_SKIP() << "curl is not installed";
  // The store holds a first survey (4 versions); a second survey of the site is POSTed
  // (the server localizes it and commits one version); the server is killed during that.
  const std::string log_b = SmallLogB(), base = BaseStore();
  const fs::path dir = TempDir("kill-serve");
  const std::string tokens = (dir / "tokens.json").string();
  const auto t = Strata("token add --file " + tokens + " --name asv-1 --role ingest");
  ASSERT_EQ(t.exit_code, 0) << t.out;
  std::string token;
  for (size_t a = 0, b; a < t.out.size(); a = b + 1) {
    b = t.out.find('\n', a);
    if (b == std::string::npos) b = t.out.size();
    if (const auto line = t.out.substr(a, b - a); !line.empty() && !line.starts_with("strata"))
      token = line;
  }
  ASSERT_FALSE(token.empty()) << t.out;

  // The reference: the same POST, uninterrupted, timed.
  const std::string ref_store = (dir / "reference").string();
  CopyStore(base, ref_store);
  double post_s = 0;
  {
    ServerProcess server(ref_store, tokens, dir / "ref-serve.out");
    ASSERT_GT(server.port, 0);
    const auto t0 = std::chrono::steady_clock::now();
    const pid_t curl = PostLog(server.port, token, log_b, dir / "ref.code", dir / "ref.body");
    EXPECT_EQ(Wait(curl).code, 0);
    post_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(Slurp(dir / "ref.code"), "201") << Slurp(dir / "ref.body");
    EXPECT_EQ(server.Stop().code, 0);
  }
  Reference ref(ref_store);
  ASSERT_EQ(ref.versions().size(), 5u);

  std::mt19937 rng(5);
  int mid_run = 0;
  for (int trial = 0; trial < 3; ++trial) {
    const std::string store = (dir / ("store-" + std::to_string(trial))).string();
    CopyStore(base, store);
    std::vector<VersionRecord> seen;
    const auto delay = std::chrono::milliseconds(
        static_cast<int>(1000 * post_s * (0.1 + 0.8 * (rng() % 1000) / 1000.0)));
    const std::string where = "trial " + std::to_string(trial) + " (server killed " +
                              std::to_string(delay.count()) + " ms into a " +
                              std::to_string(post_s) + " s POST)";
    {
      ServerProcess server(store, tokens, dir / "serve.out");
      ASSERT_GT(server.port, 0);
      const pid_t curl = PostLog(server.port, token, log_b, dir / "kill.code", dir / "kill.body");
      const bool killed = KillWhen(
          server.pid, [] { return true; }, delay, [&] { seen = StoreVersions(store); });
      Wait(curl);
      if (killed && seen.size() < ref.versions().size()) ++mid_run;  // before its version
      EXPECT_TRUE(killed || Slurp(dir / "kill.code") == "201") << where;
    }
    const auto v = Strata("verify --store " + store);
    EXPECT_EQ(v.exit_code, 0) << where << ": " << v.out;
    EXPECT_GE(seen.size(), 4u) << where;
    ExpectStillThere(seen, store, where);
    ref.Check(store, /*complete=*/false, /*grids=*/true, where);
    // A restarted server takes the same POST again and completes the job: one version
    // for the log, as in the reference (201, or 200 if it was committed before the kill).
    {
      ServerProcess server(store, tokens, dir / "serve-again.out");
      ASSERT_GT(server.port, 0);
      const pid_t curl = PostLog(server.port, token, log_b, dir / "again.code", dir / "again.body");
      EXPECT_EQ(Wait(curl).code, 0);
      const std::string code = Slurp(dir / "again.code");
      EXPECT_TRUE(code == "201" || code == "200")
          << where << ": " << code << " " << Slurp(dir / "again.body");
      EXPECT_EQ(server.Stop().code, 0) << Slurp(dir / "serve-again.out");
    }
    ExpectStillThere(seen, store, where);
    ref.Check(store, /*complete=*/true, /*grids=*/false, where + ", POSTed again");
    // No upload the killed server staged is left behind.
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(fs::path(store) / "incoming", ec))
      ADD_FAILURE() << where << ": left behind: " << e.path();
    EXPECT_EQ(Strata("verify --store " + store).exit_code, 0) << where;
  }
  EXPECT_GT(mid_run, 0) << "no kill landed mid-ingest";
  fs::remove_all(dir);
}

}  // namespace
