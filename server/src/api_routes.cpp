// The JSON API routes: site, TileJSON, versions, changes, diff, verify, WS tickets.
#include <charconv>

#include "routes.h"
#include "strata/mapping/head.h"

namespace strata::server::routes {
namespace {

using nlohmann::json;

constexpr int kMaxPageSize = 500;

json VersionJson(const mapping::VersionRecord& v, bool full) {
  json j = {
      {"id", v.id},
      {"parent", v.parent},
      {"commit_time_s", v.commit_time_s},
      {"data_time_s", {v.data_t0_s, v.data_t1_s}},
      {"vehicle", v.vehicle},
      {"log_name", v.log_name},
      {"log_sha256", v.log_sha256},
      {"counts",
       {{"pings", v.pings}, {"points", v.points}, {"rejected", v.rejected}, {"leaves", v.leaves}}},
      {"hash", mapping::ToHex(v.hash)}};
  if (full) {
    j["software"] = v.software;
    auto parse = [](const std::string& s) {
      json p = json::parse(s, nullptr, false);
      return p.is_discarded() ? json(s) : p;
    };
    j["parameters"] = parse(v.parameters);
    j["calibration"] = parse(v.calibration);
    j["bbox_voxels"] = v.bbox;
    j["delta_hash"] = mapping::ToHex(v.delta_hash);
    j["tiles_hash"] = mapping::ToHex(v.tiles_hash);
    std::string sig;
    for (unsigned char c : v.signature) {
      static const char* kHex = "0123456789abcdef";
      sig += kHex[c >> 4];
      sig += kHex[c & 15];
    }
    j["signature_ed25519"] = sig;
  }
  return j;
}

std::string BaseUrl(const HttpRequest& req, const HandlerContext& ctx) {
  if (!ctx.public_url.empty()) return ctx.public_url;
  std::string host = req.Header("host");
  for (char& c : host) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (const auto& allowed : ctx.allowed_hosts)
    if (host == allowed) return (ctx.tls ? "https://" : "http://") + host;
  return ctx.default_base;
}

}  // namespace

HttpResponse Site(const Call& c) {
  const auto& s = c.ctx.service->site();
  const LayerBounds b = c.ctx.service->Bounds("dem");
  json j = {{"name", s.name},
            {"origin",
             {{"lat_deg", s.origin_lat_deg}, {"lon_deg", s.origin_lon_deg}, {"h_m", s.origin_h_m}}},
            {"frame", "map frame: local ENU (x east, y north, z up) about the origin, metres"},
            {"vertical_datum", s.vertical_datum},
            {"water_level_m", s.water_level_m},
            {"projected_crs", s.projected_crs},
            {"tsdf", {{"voxel_m", s.tsdf.voxel_m}, {"truncation_m", s.tsdf.truncation_m}}},
            {"latest_version", c.ctx.service->latest()},
            {"public_key_pem", c.ctx.service->public_key_pem()}};
  if (b.any) {
    j["bounds"] = {b.west, b.south, b.east, b.north};
    j["zooms"] = {b.min_zoom, b.native_zoom};
  } else {
    j["bounds"] = nullptr;
  }
  return Json(j, "/api/v1/site");
}

namespace {

HttpResponse TileJson(const Call& c, const std::string& layer) {
  const std::string route = "/tiles/" + layer + ".json";
  const LayerBounds b = c.ctx.service->Bounds(layer);
  const std::string encoding = c.target.Get("encoding").value_or("terrarium");
  if (layer == "dem" && encoding != "terrarium" && encoding != "mapbox")
    return ErrorResponse(400, "encoding must be terrarium or mapbox", route);
  auto v = c.target.Get("v");
  std::string query = layer == "dem" ? "?encoding=" + encoding : "";
  if (v) query += (query.empty() ? "?v=" : "&v=") + *v;
  const std::string ext = layer == "dem" ? ".png" : ".glb";
  json j = {{"tilejson", "3.0.0"},
            {"name", c.ctx.service->site().name + " " + layer},
            {"scheme", "xyz"},
            {"tiles", {BaseUrl(c.req, c.ctx) + "/tiles/" + layer + "/{z}/{x}/{y}" + ext + query}},
            {"minzoom", b.any ? b.min_zoom : 0},
            {"maxzoom", b.any ? b.native_zoom : 0},
            {"version", std::to_string(c.ctx.service->latest())}};
  if (b.any) {
    j["bounds"] = {b.west, b.south, b.east, b.north};
    j["center"] = {(b.west + b.east) / 2, (b.south + b.north) / 2, b.min_zoom};
  }
  if (layer == "dem") j["encoding"] = encoding;
  HttpResponse r = Json(j, route);
  r.headers.emplace_back("Cache-Control",
                         "public, max-age=" + std::to_string(c.ctx.short_max_age_s));
  return r;
}

}  // namespace

HttpResponse DemTileJson(const Call& c) { return TileJson(c, "dem"); }
HttpResponse MeshTileJson(const Call& c) { return TileJson(c, "mesh"); }

HttpResponse Versions(const Call& c) {
  const std::string route = "/api/v1/versions";
  auto after = Int(c.target, "after");
  auto limit = Int(c.target, "limit");
  if (!after) return ErrorResponse(after.error(), route);
  if (!limit) return ErrorResponse(limit.error(), route);
  const int64_t n = limit->value_or(100);
  if (n < 1 || n > kMaxPageSize)
    return ErrorResponse(400, "limit must be 1.." + std::to_string(kMaxPageSize), route);
  auto vs = c.ctx.service->Versions(after->value_or(0), static_cast<int>(n));
  if (!vs) return ErrorResponse(vs.error(), route);
  json list = json::array();
  for (const auto& v : *vs) list.push_back(VersionJson(v, false));
  json j = {{"versions", list}, {"latest", c.ctx.service->latest()}};
  j["next_after"] =
      !vs->empty() && vs->back().id < c.ctx.service->latest() ? json(vs->back().id) : json(nullptr);
  return Json(j, route);
}

static Result<int64_t> IdSegment(const std::string& s) {
  int64_t id = 0;
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), id);
  if (ec != std::errc() || p != s.data() + s.size() || id < 1)
    return MakeError(ErrorCode::kInvalidArgument,
                     "version id '" + s + "' is not a positive integer");
  return id;
}

namespace {

HttpResponse VersionOrChanges(const Call& c, bool changes) {
  const std::string route = changes ? "/api/v1/versions/{id}/changes" : "/api/v1/versions/{id}";
  auto id = IdSegment(c.target.segments[3]);
  if (!id) return ErrorResponse(id.error(), route);
  if (!changes) {
    auto v = c.ctx.service->Version(*id);
    if (!v) return ErrorResponse(v.error(), route);
    return Json(VersionJson(*v, true), route);
  }
  auto rows = c.ctx.service->Changes(*id);
  if (!rows) return ErrorResponse(rows.error(), route);
  json changed = json::object(), removed = json::object();
  for (const auto& r : *rows) {
    json& list = r.removed ? removed[r.row.layer] : changed[r.row.layer];
    list.push_back({r.row.id.z, r.row.id.x, r.row.id.y});
  }
  return Json({{"id", *id}, {"changed", changed}, {"removed", removed}}, route);
}

}  // namespace

HttpResponse Version(const Call& c) { return VersionOrChanges(c, false); }
HttpResponse Changes(const Call& c) { return VersionOrChanges(c, true); }

HttpResponse Diff(const Call& c) {
  const std::string route = "/api/v1/diff";
  auto from = Int(c.target, "from");
  auto to = Int(c.target, "to");
  if (!from || !to || !*from || !*to)
    return ErrorResponse(400, "from and to (version ids) are required", route);
  auto d = c.ctx.service->Diff(**from, **to);
  if (!d) return ErrorResponse(d.error(), route);
  const auto& v = d->volumes;
  json tiles = json::array();
  for (const auto& t : d->changed_native) tiles.push_back({t.z, t.x, t.y});
  return Json({{"from", d->from},
               {"to", d->to},
               {"frame", "site ENU (metric)"},
               {"cells", v.cells},
               {"area_m2", v.area_m2},
               {"cut_m3", v.cut_m3},
               {"fill_m3", v.fill_m3},
               {"cut_area_m2", v.cut_area_m2},
               {"fill_area_m2", v.fill_area_m2},
               {"net_m3", v.net_m3},
               {"net_sigma_m3", v.net_sigma_m3},
               {"max_lowering_m", v.max_lowering_m},
               {"max_raising_m", v.max_raising_m},
               {"changed_tiles", tiles}},
              route);
}

HttpResponse Verify(const Call& c) {
  const mapping::VerifyReport r = c.ctx.service->Verify();
  return Json({{"ok", r.ok},
               {"versions_checked", r.versions},
               {"first_bad", r.first_bad ? json(r.first_bad) : json(nullptr)},
               {"problem", r.problem},
               {"checks",
                {"parent links", "delta hashes", "tile hashes", "tiles hashes", "version hashes",
                 "Ed25519 signatures"}}},
              "/api/v1/verify");
}

HttpResponse HeadRoute(const Call& c) {
  const std::string route = "/api/v1/head";
  const int64_t latest = c.ctx.service->latest();
  if (latest == 0) return ErrorResponse(404, "no versions yet: no head", route);
  auto v = c.ctx.service->Version(latest);
  if (!v) return ErrorResponse(v.error(), route);
  HttpResponse r;  // HeadJson is the body as it is
  r.route = route;
  r.headers.emplace_back("Content-Type", "application/json");
  r.headers.emplace_back("Cache-Control", "no-cache");
  r.body = Text(mapping::HeadJson(mapping::HeadOf(*v, c.ctx.service->site().name)));
  return r;
}

HttpResponse WsTicket(const Call& c) {
  const std::string route = "/api/v1/ws-ticket";
  auto who = Authenticate(c.req, c.ctx);
  if (!who) return ErrorResponse(401, "a valid bearer token is required", route);
  if (!c.ctx.tickets) return ErrorResponse(503, "tickets are not available", route);
  return Json({{"ticket", c.ctx.tickets->Issue(*who)},
               {"expires_in_s", 30},
               {"use", "/ws?ticket=<ticket>, once"}},
              route);
}

}  // namespace strata::server::routes
