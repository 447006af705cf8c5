// strata::client::Fetch: a resumable, ETag-aware tile mirror.
#include "strata/client/fetch.h"

#include <unistd.h>

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "strata/core/tiles.h"

namespace strata::client {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

/// What the mirror knows of one tile: its ETag ("-" for a 204) and the version it was
/// fetched at.
struct Known {
  std::string etag;
  int64_t version = 0;
};

constexpr const char* kStateDir = ".strata-fetch";
constexpr const char* kEtags = "etags.tsv";
constexpr const char* kManifest = "manifest.json";

/// etags.tsv: "z/x/y\tETAG\tVERSION" lines; later lines win (the file is appended to as
/// tiles complete and compacted at the end of a run). A torn last line is ignored.
std::map<std::string, Known> LoadKnown(const fs::path& file) {
  std::map<std::string, Known> out;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    const size_t a = line.find('\t'), b = line.rfind('\t');
    if (a == std::string::npos || b <= a) continue;
    int64_t v = 0;
    const char* vb = line.data() + b + 1;
    const char* ve = line.data() + line.size();
    const auto [end, ec] = std::from_chars(vb, ve, v);
    if (ec != std::errc() || end != ve || v < 1) continue;
    if (!ParseTileId(line.substr(0, a))) continue;
    out[line.substr(0, a)] = {line.substr(a + 1, b - a - 1), v};
  }
  return out;
}

Result<void> WriteFileAtomically(const fs::path& path, std::string_view bytes) {
  std::error_code ec;
  fs::create_directories(path.parent_path(), ec);
  if (ec)
    return MakeError(ErrorCode::kIo, "create " + path.parent_path().string() + ": " + ec.message());
  const fs::path tmp = path.string() + ".part" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) {
      fs::remove(tmp, ec);
      return MakeError(ErrorCode::kIo, "write " + tmp.string() + " failed (disk full?)");
    }
  }
  fs::rename(tmp, path, ec);
  if (ec) return MakeError(ErrorCode::kIo, "rename to " + path.string() + ": " + ec.message());
  return {};
}

/// The options checked (FetchOptions::IsValid), and the format: the one asked for, else the
/// layer's default (png for dem, glb for mesh).
Result<void> Validate(const FetchOptions& o, std::string* format) {
  if (std::string why; !o.IsValid(&why))
    return MakeError(ErrorCode::kInvalidArgument, "fetch options: " + why);
  *format = !o.format.empty() ? o.format : o.layer == "dem" ? "png" : "glb";
  return {};
}

/// The zoom range and the box of a mirror.
struct Extent {
  int z0 = 0, z1 = 0;
  std::array<double, 4> box{};
};

/// The zooms and box to mirror, from the options and the layer's TileJSON: the zooms
/// (by default its maxzoom) must be within its range; the box (by default its bounds) is
/// clipped to its bounds.
Result<Extent> ExtentOf(Client& client, const FetchOptions& o) {
  auto tj = client.GetJson("/tiles/" + o.layer + ".json");
  if (!tj) return tj.error();
  const int tj_min = tj->value("minzoom", 0), tj_max = tj->value("maxzoom", 0);
  const int z0 = o.min_zoom.value_or(o.max_zoom.value_or(tj_max));
  const int z1 = o.max_zoom.value_or(o.min_zoom.value_or(tj_max));
  if (z0 > z1 || z0 < tj_min || z1 > tj_max)
    return MakeError(ErrorCode::kInvalidArgument,
                     "zooms " + std::to_string(z0) + ".." + std::to_string(z1) +
                         " are outside the layer's " + std::to_string(tj_min) + ".." +
                         std::to_string(tj_max) + " (" + client.endpoint().Url() + "/tiles/" +
                         o.layer + ".json)");
  std::array<double, 4> site{-180, -85, 180, 85};
  if (tj->contains("bounds") && (*tj)["bounds"].is_array() && (*tj)["bounds"].size() == 4)
    for (int i = 0; i < 4; ++i) site[i] = (*tj)["bounds"][i].get<double>();
  const std::array<double, 4> box = o.bbox.value_or(site);
  // Only the part of the box inside the layer's bounds: beyond them every tile is a 204.
  return Extent{z0,
                z1,
                {std::max(box[0], site[0]), std::max(box[1], site[1]), std::min(box[2], site[2]),
                 std::min(box[3], site[3])}};
}

/// The version to mirror: `latest` resolved now (an empty store has none), or the pinned
/// id once the server confirms it has that version.
Result<int64_t> VersionOf(Client& client, const FetchOptions& o) {
  if (o.version == "latest") {
    auto latest = client.Latest();
    if (!latest) return latest.error();
    if (*latest == 0)
      return MakeError(ErrorCode::kNotFound, client.endpoint().Url() + ": the store is empty");
    return *latest;
  }
  const int64_t pinned = std::stoll(o.version);
  auto v = client.GetJson("/api/v1/versions/" + o.version);
  if (!v) return v.error();
  return pinned;
}

/// What a mirror is of, as manifest.json records it (a run adds the server, version, bbox
/// and zooms when it ends).
json ManifestOf(const FetchOptions& o, const std::string& format) {
  json manifest = {{"layer", o.layer},
                   {"format", format},
                   {"encoding", o.layer == "dem" && format == "png" ? o.encoding : ""}};
  return manifest;
}

/// Refuses an --out that holds a mirror of another layer, format or encoding than
/// `manifest` (per the manifest.json at `file`, if there is one).
Result<void> CheckManifest(const fs::path& file, const json& manifest, const std::string& out_dir) {
  std::ifstream in(file);
  if (!in) return {};
  const json old = json::parse(in, nullptr, false);
  for (const char* key : {"layer", "format", "encoding"})
    if (old.is_object() && old.value(key, "") != manifest[key].get<std::string>())
      return MakeError(ErrorCode::kInvalidArgument,
                       out_dir + " holds a mirror of " + old.value("layer", "?") + " " +
                           old.value("format", "?") + " " + old.value("encoding", "") +
                           "; give another --out");
  return {};
}

/// The tiles of the extent, zoom by zoom, row by row; refused when more than `max_tiles`.
Result<std::vector<TileId>> PlanTiles(const Extent& e, uint64_t max_tiles) {
  std::vector<TileId> plan;
  const auto& box = e.box;
  if (box[0] < box[2] && box[1] < box[3]) {
    MercatorRect r;
    LonLatToMercator(box[0], box[1], r.x0, r.y0);
    LonLatToMercator(box[2], box[3], r.x1, r.y1);
    for (int z = e.z0; z <= e.z1; ++z) {
      const auto range = RangeOf(r, z);
      if (static_cast<uint64_t>(range.count()) + plan.size() > max_tiles)
        return MakeError(ErrorCode::kInvalidArgument, "the bbox and zooms make more than " +
                                                          std::to_string(max_tiles) +
                                                          " tiles; narrow them");
      for (int y = range.y0; y <= range.y1; ++y)
        for (int x = range.x0; x <= range.x1; ++x) plan.push_back({z, x, y});
    }
  }
  return plan;
}

/// One run's mirroring at one version: the tiles known from earlier runs (loaded from
/// etags.tsv when made), the journal of the tiles this run completes, and the report.
class Mirror {
 public:
  Mirror(Client& client, const FetchOptions& o, const std::string& format, const fs::path& out,
         int64_t version)
      : client_(client),
        o_(o),
        format_(format),
        out_(out),
        state_(out / kStateDir),
        known_(LoadKnown(state_ / kEtags)),
        query_("?v=" + std::to_string(version) +
               (o.layer == "dem" && format == "png" ? "&encoding=" + o.encoding : "")) {
    report_.version = version;
  }

  /// Mirrors the planned tiles in order, journaling each as it completes and reporting
  /// progress after each; stops at the first failure.
  Result<void> Tiles(const std::vector<TileId>& plan, const FetchProgress& progress) {
    report_.planned = plan.size();
    // Appended as tiles complete, so that an interrupted run resumes where it was.
    journal_.open(state_ / kEtags, std::ios::app);
    uint64_t done = 0;
    for (const auto& t : plan) {
      if (auto r = Tile(t); !r) return r;
      if (progress) progress(++done, report_.planned);
    }
    return {};
  }

  /// Ends the run: the journal closed and compacted to one line per tile, then
  /// the manifest `m` written with the server, version and extent of the mirror.
  Result<FetchReport> Finish(json m, const Extent& e) {
    journal_.close();
    // Compact the journal: one line per tile.
    std::ostringstream compact;
    for (const auto& [key, k] : known_)
      compact << key << '\t' << k.etag << '\t' << k.version << '\n';
    if (auto w = WriteFileAtomically(state_ / kEtags, compact.str()); !w) return w.error();
    m["server"] = client_.endpoint().Url();
    m["version"] = report_.version;
    m["bbox"] = e.box;
    m["zooms"] = {e.z0, e.z1};
    if (auto w = WriteFileAtomically(state_ / kManifest, m.dump(2) + "\n"); !w) return w.error();
    return report_;
  }

 private:
  /// One tile: kept when mirrored already at this version (immutable on the server);
  /// otherwise requested, with If-None-Match when its file and ETag are known, and then
  /// written (200), kept (304) or removed (204), and journaled.
  Result<void> Tile(const TileId& t) {
    const std::string key = t.ToString();
    const fs::path file =
        out_ / std::to_string(t.z) / std::to_string(t.x) / (std::to_string(t.y) + "." + format_);
    const auto it = known_.find(key);
    const bool have = fs::exists(file);
    const bool was_empty = it != known_.end() && it->second.etag == "-";
    if (it != known_.end() && it->second.version == report_.version && (was_empty || have)) {
      ++report_.kept;  // the same version: immutable on the server
      return {};
    }
    const std::string inm = it != known_.end() && have && !was_empty ? it->second.etag : "";
    const std::string target = "/tiles/" + o_.layer + "/" + key + "." + format_ + query_;
    auto r = client_.Get(target, inm);
    if (!r) return r.error();
    if (r->status == 200) {
      if (auto w = WriteFileAtomically(file, r->body); !w) return w.error();
      report_.bytes += r->body.size();
      ++report_.downloaded;
      Record(key, r->etag.empty() ? "-" : r->etag);
    } else if (r->status == 304 && !inm.empty()) {
      ++report_.not_modified;
      Record(key, it->second.etag);
    } else if (r->status == 204) {
      std::error_code ec;
      fs::remove(file, ec);
      ++report_.empty;
      Record(key, "-");
    } else {
      return MakeError(r->status == 404 ? ErrorCode::kNotFound : ErrorCode::kIo,
                       "tile " + o_.layer + " " + key + ": " + std::to_string(r->status) + ": " +
                           r->ErrorText());
    }
    return {};
  }

  /// Notes tile `key` as mirrored at this version with `etag`, in memory and (flushed)
  /// in the journal.
  void Record(const std::string& key, const std::string& etag) {
    known_[key] = {etag, report_.version};
    journal_ << key << '\t' << etag << '\t' << report_.version << '\n';
    journal_.flush();
  }

  Client& client_;
  const FetchOptions& o_;
  const std::string format_;
  const fs::path out_, state_;
  std::map<std::string, Known> known_;
  /// The query of every tile request: the version pinned, and the encoding of dem png.
  const std::string query_;
  std::ofstream journal_;
  FetchReport report_;
};

}  // namespace

Result<FetchReport> Fetch(Client& client, const FetchOptions& o, const FetchProgress& progress) {
  std::string format;
  if (auto r = Validate(o, &format); !r) return r.error();
  auto extent = ExtentOf(client, o);
  if (!extent) return extent.error();
  auto version = VersionOf(client, o);
  if (!version) return version.error();
  const fs::path out(o.out_dir), state = out / kStateDir;
  const json manifest = ManifestOf(o, format);
  if (auto r = CheckManifest(state / kManifest, manifest, o.out_dir); !r) return r.error();
  std::error_code ec;
  fs::create_directories(state, ec);
  if (ec) return MakeError(ErrorCode::kIo, "create " + state.string() + ": " + ec.message());
  Mirror mirror(client, o, format, out, *version);
  auto plan = PlanTiles(*extent, o.max_tiles);
  if (!plan) return plan.error();
  if (auto r = mirror.Tiles(*plan, progress); !r) return r.error();
  return mirror.Finish(manifest, *extent);
}

}  // namespace strata::client
