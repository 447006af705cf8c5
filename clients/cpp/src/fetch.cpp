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

Result<void> Validate(const FetchOptions& o, std::string* format) {
  auto bad = [](const std::string& m) { return MakeError(ErrorCode::kInvalidArgument, m); };
  if (o.out_dir.empty()) return bad("--out is required");
  if (o.layer == "dem") {
    *format = o.format.empty() ? "png" : o.format;
    if (*format != "png" && *format != "tif" && *format != "f32")
      return bad("--format for dem must be png, tif or f32, not '" + *format + "'");
    if (o.encoding != "terrarium" && o.encoding != "mapbox")
      return bad("--encoding must be terrarium or mapbox, not '" + o.encoding + "'");
  } else if (o.layer == "mesh") {
    *format = o.format.empty() ? "glb" : o.format;
    if (*format != "glb") return bad("--format for mesh must be glb, not '" + *format + "'");
  } else {
    return bad("--layer must be dem or mesh, not '" + o.layer + "'");
  }
  if (o.bbox) {
    const auto& b = *o.bbox;
    for (double d : b)
      if (!std::isfinite(d)) return bad("--bbox has a non-finite number");
    if (b[0] < -180 || b[2] > 180 || b[0] >= b[2] || b[1] < -90 || b[3] > 90 || b[1] >= b[3])
      return bad("--bbox must be west,south,east,north with west < east, south < north");
  }
  if (o.version != "latest") {
    int64_t v = 0;
    const auto [end, ec] =
        std::from_chars(o.version.data(), o.version.data() + o.version.size(), v);
    if (ec != std::errc() || end != o.version.data() + o.version.size() || v < 1)
      return bad("--version must be latest or a version id, not '" + o.version + "'");
  }
  return {};
}

}  // namespace

Result<FetchReport> Fetch(Client& client, const FetchOptions& o, const FetchProgress& progress) {
  std::string format;
  if (auto r = Validate(o, &format); !r) return r.error();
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
  std::array<double, 4> box = o.bbox.value_or(site);
  // Only the part of the box inside the layer's bounds: beyond them every tile is a 204.
  box = {std::max(box[0], site[0]), std::max(box[1], site[1]), std::min(box[2], site[2]),
         std::min(box[3], site[3])};

  FetchReport report;
  if (o.version == "latest") {
    auto latest = client.Latest();
    if (!latest) return latest.error();
    if (*latest == 0)
      return MakeError(ErrorCode::kNotFound, client.endpoint().Url() + ": the store is empty");
    report.version = *latest;
  } else {
    report.version = std::stoll(o.version);
    auto v = client.GetJson("/api/v1/versions/" + o.version);
    if (!v) return v.error();
  }

  const fs::path out(o.out_dir), state = out / kStateDir;
  const json manifest = {{"layer", o.layer},
                         {"format", format},
                         {"encoding", o.layer == "dem" && format == "png" ? o.encoding : ""}};
  {
    std::ifstream in(state / kManifest);
    if (in) {
      const json old = json::parse(in, nullptr, false);
      for (const char* key : {"layer", "format", "encoding"})
        if (old.is_object() && old.value(key, "") != manifest[key].get<std::string>())
          return MakeError(ErrorCode::kInvalidArgument,
                           o.out_dir + " holds a mirror of " + old.value("layer", "?") + " " +
                               old.value("format", "?") + " " + old.value("encoding", "") +
                               "; give another --out");
    }
  }
  std::error_code ec;
  fs::create_directories(state, ec);
  if (ec) return MakeError(ErrorCode::kIo, "create " + state.string() + ": " + ec.message());
  std::map<std::string, Known> known = LoadKnown(state / kEtags);

  std::vector<TileId> plan;
  if (box[0] < box[2] && box[1] < box[3]) {
    MercatorRect r;
    LonLatToMercator(box[0], box[1], r.x0, r.y0);
    LonLatToMercator(box[2], box[3], r.x1, r.y1);
    for (int z = z0; z <= z1; ++z) {
      const auto range = RangeOf(r, z);
      if (static_cast<uint64_t>(range.count()) + plan.size() > o.max_tiles)
        return MakeError(ErrorCode::kInvalidArgument, "the bbox and zooms make more than " +
                                                          std::to_string(o.max_tiles) +
                                                          " tiles; narrow them");
      for (int y = range.y0; y <= range.y1; ++y)
        for (int x = range.x0; x <= range.x1; ++x) plan.push_back({z, x, y});
    }
  }
  report.planned = plan.size();

  // Appended as tiles complete, so that an interrupted run resumes where it was.
  std::ofstream journal(state / kEtags, std::ios::app);
  auto record = [&](const std::string& key, const std::string& etag) {
    known[key] = {etag, report.version};
    journal << key << '\t' << etag << '\t' << report.version << '\n';
    journal.flush();
  };
  const std::string query = "?v=" + std::to_string(report.version) +
                            (o.layer == "dem" && format == "png" ? "&encoding=" + o.encoding : "");
  uint64_t done = 0;
  for (const auto& t : plan) {
    const std::string key = t.ToString();
    const fs::path file =
        out / std::to_string(t.z) / std::to_string(t.x) / (std::to_string(t.y) + "." + format);
    const auto it = known.find(key);
    const bool have = fs::exists(file);
    const bool was_empty = it != known.end() && it->second.etag == "-";
    if (it != known.end() && it->second.version == report.version && (was_empty || have)) {
      ++report.kept;  // the same version: immutable on the server
    } else {
      const std::string inm = it != known.end() && have && !was_empty ? it->second.etag : "";
      const std::string target = "/tiles/" + o.layer + "/" + key + "." + format + query;
      auto r = client.Get(target, inm);
      if (!r) return r.error();
      if (r->status == 200) {
        if (auto w = WriteFileAtomically(file, r->body); !w) return w.error();
        report.bytes += r->body.size();
        ++report.downloaded;
        record(key, r->etag.empty() ? "-" : r->etag);
      } else if (r->status == 304 && !inm.empty()) {
        ++report.not_modified;
        record(key, it->second.etag);
      } else if (r->status == 204) {
        fs::remove(file, ec);
        ++report.empty;
        record(key, "-");
      } else {
        return MakeError(r->status == 404 ? ErrorCode::kNotFound : ErrorCode::kIo,
                         "tile " + o.layer + " " + key + ": " + std::to_string(r->status) + ": " +
                             r->ErrorText());
      }
    }
    if (progress) progress(++done, report.planned);
  }
  journal.close();
  // Compact the journal: one line per tile.
  std::ostringstream compact;
  for (const auto& [key, k] : known) compact << key << '\t' << k.etag << '\t' << k.version << '\n';
  if (auto w = WriteFileAtomically(state / kEtags, compact.str()); !w) return w.error();
  json m = manifest;
  m["server"] = client.endpoint().Url();
  m["version"] = report.version;
  m["bbox"] = box;
  m["zooms"] = {z0, z1};
  if (auto w = WriteFileAtomically(state / kManifest, m.dump(2) + "\n"); !w) return w.error();
  return report;
}

}  // namespace strata::client
