// Token auth: hashed token file, roles, Authorization and subprotocol forms, AddToken
// round trip, one-time tickets with an injected clock.
#include "strata/server/auth.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

namespace strata::server {
namespace {

namespace fs = std::filesystem;

std::string FileWith(const std::string& token, const std::string& role = "ingest",
                     const std::string& read = "open") {
  return R"({"read":")" + read + R"(","tokens":[{"name":"asv-1","role":")" + role +
         R"(","sha256":")" + ToHex(HashToken(token)) + R"("}]})";
}

class TempDir : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("strata_auth_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST(Roles, OrderAndNames) {
  EXPECT_TRUE(Allows(Role::kAdmin, Role::kIngest));
  EXPECT_TRUE(Allows(Role::kIngest, Role::kRead));
  EXPECT_TRUE(Allows(Role::kRead, Role::kRead));
  EXPECT_FALSE(Allows(Role::kRead, Role::kIngest));
  EXPECT_FALSE(Allows(Role::kIngest, Role::kAdmin));
  for (Role r : {Role::kRead, Role::kIngest, Role::kAdmin}) EXPECT_EQ(ParseRole(ToString(r)), r);
  EXPECT_EQ(ParseRole("Admin"), std::nullopt);
  EXPECT_EQ(ParseRole(""), std::nullopt);
}

TEST(HashToken, KnownVector) {
  // SHA-256("abc"), FIPS 180-2 appendix B.1.
  EXPECT_EQ(ToHex(HashToken("abc")),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(GenerateToken, RandomBase64Url) {
  std::set<std::string> seen;
  for (int i = 0; i < 100; ++i) {
    const std::string t = GenerateToken();
    EXPECT_EQ(t.size(), 43u);  // ceil(256 / 6)
    for (char c : t)
      EXPECT_TRUE(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_');
    seen.insert(t);
  }
  EXPECT_EQ(seen.size(), 100u);
}

TEST(Auth, RightTokenGetsItsRoleWrongTokenNothing) {
  const std::string good = GenerateToken();
  auto file = ParseTokenFile(FileWith(good, "admin", "token"), "t.json");
  ASSERT_TRUE(file.ok()) << file.error().message;
  const Auth auth(*file);
  EXPECT_EQ(auth.read_access(), ReadAccess::kToken);
  EXPECT_EQ(auth.Authorize(good), (Principal{"asv-1", Role::kAdmin}));
  EXPECT_EQ(auth.Authorize(good + "x"), std::nullopt);
  EXPECT_EQ(auth.Authorize(good.substr(1)), std::nullopt);
  EXPECT_EQ(auth.Authorize(""), std::nullopt);
  EXPECT_EQ(auth.Authorize(ToHex(HashToken(good))), std::nullopt);  // the hash is no token
  EXPECT_EQ(auth.Authorize(std::string(kMaxTokenBytes + 1, 'a')), std::nullopt);
}

TEST(Auth, SeveralEntriesEachFound) {
  TokenFile file;
  std::vector<std::string> tokens;
  for (int i = 0; i < 5; ++i) {
    tokens.push_back(GenerateToken());
    file.tokens.push_back(
        {"t" + std::to_string(i), i % 2 ? Role::kIngest : Role::kRead, HashToken(tokens.back())});
  }
  const Auth auth(file);
  for (int i = 0; i < 5; ++i) {
    auto p = auth.Authorize(tokens[i]);
    ASSERT_TRUE(p.has_value()) << i;
    EXPECT_EQ(p->name, "t" + std::to_string(i));
    EXPECT_EQ(p->role, file.tokens[i].role);
  }
}

TEST(Auth, NoFileMeansOpenReadsAndNoTokens) {
  const Auth none;
  EXPECT_EQ(none.read_access(), ReadAccess::kOpen);
  EXPECT_TRUE(none.entries().empty());
  EXPECT_EQ(none.Authorize(GenerateToken()), std::nullopt);
}

TEST(ParseTokenFile, ErrorsNameTheFieldAndEntry) {
  const std::string ok = ToHex(HashToken("x"));
  struct Case {
    std::string json, expect;
  };
  const std::vector<Case> cases = {
      {"{", "not JSON"},
      {"[]", "expected an object"},
      {R"({"tokens":[]})", "read:"},
      {R"({"read":"closed","tokens":[]})", "read:"},
      {R"({"read":"open"})", "tokens:"},
      {R"({"read":"open","tokens":[],"extra":1})", "unknown field (fields: read, tokens)"},
      {R"({"read":"open","tokens":[{"name":"a","role":"ingest","sha256":")" + ok +
           R"("},{"name":"b","role":"root","sha256":")" + ok + R"("}]})",
       "tokens[1].role"},
      {R"({"read":"open","tokens":[{"name":"a","role":"read","sha256":"abc"}]})",
       "tokens[0].sha256"},
      {R"({"read":"open","tokens":[{"name":"a b","role":"read","sha256":")" + ok + R"("}]})",
       "tokens[0].name"},
      {R"({"read":"open","tokens":[{"role":"read","sha256":")" + ok + R"("}]})", "tokens[0].name"},
      {R"({"read":"open","tokens":[{"name":"a","role":"read","sha256":")" + ok +
           R"("},{"name":"a","role":"read","sha256":")" + ToHex(HashToken("y")) + R"("}]})",
       "tokens[1].name: duplicate"},
      {R"({"read":"open","tokens":[{"name":"a","role":"read","sha256":")" + ok +
           R"("},{"name":"b","role":"read","sha256":")" + ok + R"("}]})",
       "tokens[1].sha256: same token"},
      {R"({"read":"open","tokens":[7]})", "tokens[0]: expected an object"},
  };
  for (const Case& c : cases) {
    auto r = ParseTokenFile(c.json, "tokens.json");
    ASSERT_FALSE(r.ok()) << c.json;
    EXPECT_EQ(r.error().code, ErrorCode::kCorrupt);
    EXPECT_NE(r.error().message.find("tokens.json: "), std::string::npos) << r.error().message;
    EXPECT_NE(r.error().message.find(c.expect), std::string::npos)
        << r.error().message << " lacks " << c.expect;
  }
}

TEST(ParseTokenFile, NeverEchoesAPlaintextToken) {
  const std::string secret = "PLAINTEXT-SECRET-1234567890";
  for (const std::string& text :
       {R"({"read":"open","tokens":[{"name":"a","role":"read","token":")" + secret + R"("}]})",
        R"({"read":"open","tokens":[{"name":"a","role":"read","sha256":")" + secret + R"("}]})",
        R"({"read":"open","tokens":[{"name":"a","role":")" + secret + R"(","sha256":"0"}]})",
        R"({"read":"open","tokens":[{"name":")" + secret + R"( ","role":"read"}]})",
        R"({"read":"open","tokens":[)" + secret + "]}", R"({")" + secret + R"(":1})"}) {
    auto r = ParseTokenFile(text, "f");
    ASSERT_FALSE(r.ok()) << text;
    EXPECT_EQ(r.error().message.find("SECRET"), std::string::npos) << r.error().message;
  }
}

TEST_F(TempDir, AddTokenRoundTrip) {
  const std::string path = (dir_ / "tokens.json").string();
  auto missing = LoadAuth(path);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code, ErrorCode::kIo);

  auto first = AddToken(path, "asv-1", Role::kIngest);
  ASSERT_TRUE(first.ok()) << first.error().message;
  auto second = AddToken(path, "auditor", Role::kRead);
  ASSERT_TRUE(second.ok()) << second.error().message;
  EXPECT_NE(*first, *second);

  struct stat st {};
  ASSERT_EQ(::stat(path.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  std::ifstream in(path);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(text.find(*first), std::string::npos) << "the file holds only hashes";
  EXPECT_NE(text.find(ToHex(HashToken(*first))), std::string::npos);

  auto auth = LoadAuth(path);
  ASSERT_TRUE(auth.ok()) << auth.error().message;
  EXPECT_EQ(auth->read_access(), ReadAccess::kOpen);
  EXPECT_EQ(auth->Authorize(*first), (Principal{"asv-1", Role::kIngest}));
  EXPECT_EQ(auth->Authorize(*second), (Principal{"auditor", Role::kRead}));

  // Same name again: rotation; the old token stops working, the other entry stays.
  auto rotated = AddToken(path, "asv-1", Role::kAdmin);
  ASSERT_TRUE(rotated.ok());
  auth = LoadAuth(path);
  ASSERT_TRUE(auth.ok());
  EXPECT_EQ(auth->entries().size(), 2u);
  EXPECT_EQ(auth->Authorize(*first), std::nullopt);
  EXPECT_EQ(auth->Authorize(*rotated), (Principal{"asv-1", Role::kAdmin}));
  EXPECT_EQ(auth->Authorize(*second), (Principal{"auditor", Role::kRead}));
  // No temporary left behind.
  EXPECT_EQ(std::distance(fs::directory_iterator(dir_), fs::directory_iterator()), 1);
}

TEST_F(TempDir, AddTokenRefusesBadNamesAndBadFiles) {
  const std::string path = (dir_ / "tokens.json").string();
  for (const char* bad : {"", "a b", "a\nb", "ä", "x/y"}) {
    auto r = AddToken(path, bad, Role::kRead);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  }
  EXPECT_FALSE(AddToken(path, std::string(65, 'a'), Role::kRead).ok());
  EXPECT_FALSE(fs::exists(path));
  std::ofstream(path) << "{not json";
  auto r = AddToken(path, "ok", Role::kRead);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kCorrupt);
  auto unwritable = AddToken((dir_ / "no-such-dir" / "t.json").string(), "ok", Role::kRead);
  ASSERT_FALSE(unwritable.ok());
  EXPECT_EQ(unwritable.error().code, ErrorCode::kIo);
}

TEST(SerializeTokenFile, ParsesBack) {
  TokenFile f{ReadAccess::kToken,
              {{"a", Role::kAdmin, HashToken("1")}, {"b", Role::kRead, HashToken("2")}}};
  auto back = ParseTokenFile(SerializeTokenFile(f), "s");
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->read, ReadAccess::kToken);
  ASSERT_EQ(back->tokens.size(), 2u);
  EXPECT_EQ(back->tokens[1].name, "b");
  EXPECT_EQ(back->tokens[0].role, Role::kAdmin);
  EXPECT_EQ(back->tokens[1].sha256, HashToken("2"));
}

TEST(BearerToken, Forms) {
  EXPECT_EQ(BearerToken("Bearer abc-DEF_123"), "abc-DEF_123");
  EXPECT_EQ(BearerToken("bearer abc"), "abc");
  EXPECT_EQ(BearerToken("BEARER  abc== "), "abc==");
  EXPECT_EQ(BearerToken("Bearer a.b~c+d/e"), "a.b~c+d/e");
  for (const char* bad :
       {"", "Bearer", "Bearer ", "Basic dXNlcjpwYXNz", "Bearerabc", "Bearer a b", "Bearer =abc",
        "Bearer ab=c", "Bearer a\"b", "Token abc", "Bearer\tabc"}) {
    EXPECT_EQ(BearerToken(bad), std::nullopt) << bad;
  }
}

TEST(ParseWsProtocols, SubprotocolCarriesTheToken) {
  auto p = ParseWsProtocols("strata.v1, bearer.abc_DEF-1");
  ASSERT_TRUE(p.ok()) << p.error().message;
  EXPECT_TRUE(p->strata_v1);
  EXPECT_EQ(p->token, "abc_DEF-1");
  auto reversed = ParseWsProtocols("bearer.xyz,strata.v1");
  ASSERT_TRUE(reversed.ok());
  EXPECT_EQ(reversed->token, "xyz");
  auto plain = ParseWsProtocols("strata.v1");
  ASSERT_TRUE(plain.ok());
  EXPECT_TRUE(plain->strata_v1);
  EXPECT_FALSE(plain->token);
  auto none = ParseWsProtocols("");
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->strata_v1);
  auto other = ParseWsProtocols("graphql-ws, bearer.t");
  ASSERT_TRUE(other.ok());
  EXPECT_FALSE(other->strata_v1);  // the server refuses: a token without strata.v1
  EXPECT_EQ(other->token, "t");
  for (const char* bad :
       {"strata.v1,", ",strata.v1", "strata.v1,,x", "bearer.", "bearer.a, bearer.b",
        "strata.v1, bearer.a b", "strata v1", "a,b,c,d,e,f,g,h,i", "x;y"}) {
    auto r = ParseWsProtocols(bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.error().message.find("bearer.a"), std::string::npos) << r.error().message;
  }
}

struct FakeClock {
  std::chrono::steady_clock::time_point now{};
  TicketBook::Clock Fn() {
    return [this] { return now; };
  }
};

TEST(TicketBook, SingleUse) {
  FakeClock clock;
  TicketBook book({}, clock.Fn());
  const Principal who{"browser", Role::kRead};
  const std::string t = book.Issue(who);
  EXPECT_EQ(book.size(), 1u);
  EXPECT_EQ(book.Redeem(t), who);
  EXPECT_EQ(book.Redeem(t), std::nullopt);
  EXPECT_EQ(book.size(), 0u);
  EXPECT_EQ(book.Redeem("never-issued"), std::nullopt);
  EXPECT_EQ(book.Redeem(""), std::nullopt);
}

TEST(TicketBook, ExpiresAfterItsLifetime) {
  FakeClock clock;
  TicketBook book({.lifetime = std::chrono::seconds(30)}, clock.Fn());
  const std::string early = book.Issue({"a", Role::kIngest});
  const std::string late = book.Issue({"b", Role::kRead});
  clock.now += std::chrono::milliseconds(29'999);
  EXPECT_EQ(book.Redeem(early), (Principal{"a", Role::kIngest}));
  clock.now += std::chrono::milliseconds(1);
  EXPECT_EQ(book.Redeem(late), std::nullopt);  // exactly 30 s: expired
  EXPECT_EQ(book.size(), 0u);                  // and removed
  // Expired tickets are dropped when the next one is issued.
  book.Issue({"c", Role::kRead});
  clock.now += std::chrono::seconds(31);
  book.Issue({"d", Role::kRead});
  EXPECT_EQ(book.size(), 1u);
}

TEST(TicketBook, BoundedOldestEvicted) {
  FakeClock clock;
  TicketBook book({.lifetime = std::chrono::seconds(30), .max_tickets = 3}, clock.Fn());
  std::vector<std::string> t;
  for (int i = 0; i < 5; ++i) t.push_back(book.Issue({"p" + std::to_string(i), Role::kRead}));
  EXPECT_EQ(book.size(), 3u);
  EXPECT_EQ(book.Redeem(t[0]), std::nullopt);
  EXPECT_EQ(book.Redeem(t[1]), std::nullopt);
  EXPECT_EQ(book.Redeem(t[4])->name, "p4");
  EXPECT_EQ(book.Redeem(t[2])->name, "p2");
}

TEST(TicketBook, ConcurrentIssueAndRedeem) {
  TicketBook book;
  std::atomic<int> redeemed{0};
  std::vector<std::thread> threads;
  for (int i = 0; i < 4; ++i) {
    threads.emplace_back([&, i] {
      for (int k = 0; k < 200; ++k) {
        const std::string t = book.Issue({"t" + std::to_string(i), Role::kRead});
        if (book.Redeem(t)) ++redeemed;
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(redeemed.load(), 800);
  EXPECT_EQ(book.size(), 0u);
}

}  // namespace
}  // namespace strata::server
