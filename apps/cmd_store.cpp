// strata ingest | versions | verify
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "progress.h"
#include "strata/ingest/ingest_log.h"
#include "strata/ingest/scan_loop.h"
#include "strata/mapping/head.h"
#include "strata/mapping/signing.h"
#include "strata/mapping/store.h"
#include "strata/mapping/verify.h"

namespace strata::apps {
namespace {

using nlohmann::json;

void RunIngest(const ingest::IngestOptions& o) {
  ingest::IngestSummary s;
  {
    // In the work's unit, bytes of the log read: twice with a smoothed registration (its
    // first pass, then the ingest pass). A log without a size (a FIFO) is refused by the
    // reader anyway.
    const uint64_t size = ingest::FileBytes(o.log_path);
    const uint64_t reads = o.register_to_map && !o.register_causal ? 2 : 1;
    Progress progress(
        "ingesting " + o.log_path + (reads == 2 ? " (read twice: registration, integration)" : ""),
        reads * size);
    s = Unwrap(ingest::IngestLog(
        o, [&](double f) { progress.Update(static_cast<uint64_t>(f * double(reads * size))); }));
  }
  if (s.already_ingested) {
    std::printf("%s (sha256 %s) is already in the store as version(s)", o.log_path.c_str(),
                s.log_sha256.c_str());
    for (auto v : s.versions) std::printf(" %lld", static_cast<long long>(v));
    std::printf("; nothing to do\n");
    return;
  }
  if (s.localized) std::printf("poses: localized from the log's navigation records\n");
  if (o.register_to_map) {
    const auto& g = s.registration;
    std::printf(
        "registration: %llu windows, %llu aligned, %llu refused (%llu too few soundings "
        "on the map, %llu beyond the covariance, %llu no finite solution); %llu "
        "restarts; largest correction %.3f m\n",
        static_cast<unsigned long long>(g.windows), static_cast<unsigned long long>(g.accepted),
        static_cast<unsigned long long>(g.refused_few_points + g.refused_gate + g.refused_solve),
        static_cast<unsigned long long>(g.refused_few_points),
        static_cast<unsigned long long>(g.refused_gate),
        static_cast<unsigned long long>(g.refused_solve),
        static_cast<unsigned long long>(g.restarts), g.max_correction_pos_m);
    if (g.bad_covariance > 0)
      std::printf(
          "warning: %llu windows had a localization covariance that is not one (NaN or "
          "a variance <= 0); the default sigmas were used there\n",
          static_cast<unsigned long long>(g.bad_covariance));
  }
  std::printf("committed %zu version(s):", s.versions.size());
  for (auto v : s.versions) std::printf(" %lld", static_cast<long long>(v));
  const auto& p = s.prep;
  std::printf(
      "\n%llu scans, %llu beams: %llu kept; dropped %llu no detection, %llu bad values, %llu range "
      "gate, "
      "%llu angle gate, %llu quality gate, %llu without a pose\n",
      (unsigned long long)s.scans, (unsigned long long)p.beams, (unsigned long long)p.kept,
      (unsigned long long)p.no_detection, (unsigned long long)p.bad_value,
      (unsigned long long)p.range_gate, (unsigned long long)p.angle_gate,
      (unsigned long long)p.quality_gate, (unsigned long long)p.no_pose);
  std::printf("TSDF: %llu voxel updates, %llu solid voxels eroded by free space (%llu removed)\n",
              (unsigned long long)s.tsdf.surface_updates, (unsigned long long)s.tsdf.carved,
              (unsigned long long)s.tsdf.removed);
  if (s.truncated_bytes)
    std::printf("warning: truncated tail of %llu bytes dropped\n",
                (unsigned long long)s.truncated_bytes);
  if (s.duplicates)
    std::printf("warning: %llu duplicated scan record(s) integrated once\n",
                (unsigned long long)s.duplicates);
  if (s.already_in_store)
    std::printf(
        "%llu scan(s) already in the store (brought by another log or upload) left out: "
        "each scan is integrated once\n",
        (unsigned long long)s.already_in_store);
  for (const auto& k : s.skipped)
    std::printf("warning: skipped %llu corrupt bytes at byte offset %llu: %s\n",
                (unsigned long long)k.bytes, (unsigned long long)k.offset, k.reason.c_str());
}

json VersionJson(const mapping::VersionRecord& v) {
  return {
      {"id", v.id},
      {"parent", v.parent},
      {"commit_time_s", v.commit_time_s},
      {"data_time_s", {v.data_t0_s, v.data_t1_s}},
      {"source", {{"vehicle", v.vehicle}, {"log", v.log_name}, {"log_sha256", v.log_sha256}}},
      {"software", v.software},
      {"parameters", json::parse(v.parameters, nullptr, false)},
      {"calibration", json::parse(v.calibration, nullptr, false)},
      {"counts",
       {{"pings", v.pings}, {"points", v.points}, {"rejected", v.rejected}, {"leaves", v.leaves}}},
      {"bbox_voxels", v.bbox},
      {"delta_hash", mapping::ToHex(v.delta_hash)},
      {"hash", mapping::ToHex(v.hash)}};
}

void RunVersions(const std::string& dir, bool as_json, bool public_key, bool head) {
  auto store = Unwrap(mapping::OpenSqliteStore(dir, mapping::OpenMode::kRead));
  if (public_key) {
    std::printf("%s", store->public_key_pem().c_str());
    return;
  }
  const auto versions = Unwrap(store->Versions());
  if (head) {
    if (versions.empty()) throw DataError("store " + dir + " has no versions: no head yet");
    std::printf("%s\n",
                mapping::HeadJson(mapping::HeadOf(versions.back(), store->site().name)).c_str());
    return;
  }
  if (as_json) {
    json j = json::array();
    for (const auto& v : versions) j.push_back(VersionJson(v));
    std::printf("%s\n", j.dump(2).c_str());
    return;
  }
  std::printf("%5s %6s %-24s %-14s %8s %10s %8s  %s\n", "id", "parent", "log", "vehicle", "pings",
              "points", "leaves", "hash");
  for (const auto& v : versions) {
    std::printf("%5lld %6lld %-24s %-14s %8llu %10llu %8llu  %.16s\n", (long long)v.id,
                (long long)v.parent, v.log_name.c_str(), v.vehicle.c_str(),
                (unsigned long long)v.pings, (unsigned long long)v.points,
                (unsigned long long)v.leaves, mapping::ToHex(v.hash).c_str());
  }
  if (versions.empty()) std::printf("(no versions)\n");
}

void RunVerify(const std::string& dir, const std::string& pubkey_path,
               const std::string& head_path) {
  auto store = Unwrap(mapping::OpenSqliteStore(dir, mapping::OpenMode::kRead));
  std::string pem = store->public_key_pem();
  if (!pubkey_path.empty()) {
    std::ifstream in(pubkey_path);
    if (!in) throw DataError("cannot read " + pubkey_path);
    pem.assign(std::istreambuf_iterator<char>(in), {});
  }
  const auto key = Unwrap(mapping::SiteKey::FromPem(pem));
  const auto r = mapping::VerifyStore(*store, key);
  if (!r.ok)
    throw DataError("version " + std::to_string(r.first_bad) + " fails verification: " + r.problem);
  if (!head_path.empty()) {
    std::ifstream in(head_path);
    if (!in) throw DataError("cannot read " + head_path);
    const auto head = mapping::ParseHead(std::string(std::istreambuf_iterator<char>(in), {}));
    if (!head) throw DataError(head_path + ": " + head.error().message);
    if (auto ok = mapping::CheckHead(*store, key, *head); !ok)
      throw DataError(head_path + ": " + ok.error().message);
    std::printf("ok: the store still reaches the head of %s (version %lld)\n", head_path.c_str(),
                (long long)head->version);
  }
  std::printf(
      "ok: %lld versions, hash chain, delta hashes and signatures verified%s\n",
      (long long)r.versions,
      pubkey_path.empty()
          ? " (with the store's own public key; pass --pubkey to check against a published one)"
          : "");
}

}  // namespace

void RegisterStoreCommands(CLI::App& app) {
  auto o = std::make_shared<ingest::IngestOptions>();
  auto* ingest =
      app.add_subcommand("ingest", "Integrate a vehicle log into a store as new version(s)");
  ingest->add_option("LOG", o->log_path, "vehicle log (.slog)")
      ->required()
      ->check(CLI::ExistingFile);
  ingest
      ->add_option("--store", o->store_dir,
                   "store directory (created from the log's site if missing)")
      ->required();
  ingest
      ->add_option("--poses", o->poses_path,
                   "trajectory T_map_body (TUM); default: the log's pose records, else the log "
                   "localized (strata localize)")
      ->check(CLI::ExistingFile);
  ingest
      ->add_option("--version-every", o->version_every_s,
                   "commit a version every S seconds of data (0: one per log)")
      ->check(CLI::NonNegativeNumber);
  ingest->add_option("--weight", o->weight, "weight factor of this log's sonar")
      ->check(CLI::PositiveNumber);
  auto model = std::make_shared<std::string>("ray");
  ingest
      ->add_option("--sensor-model", *model,
                   "ray: one ray per beam; beam: the beam's cone (its width from the ping)")
      ->check(CLI::IsMember({"ray", "beam"}))
      ->capture_default_str();
  ingest->add_flag("--skip-corrupt", o->skip_corrupt, "resync past corrupt records");
  auto* reg_flag =
      ingest->add_flag("--register", o->register_to_map,
                       "align each window of pings to the store's map (gated by the "
                       "localization's covariance), smooth the windows' corrections and "
                       "integrate at the corrected poses");
  ingest
      ->add_option("--registered-poses", o->registered_poses_path,
                   "with --register: write the scans' corrected poses here (TUM)")
      ->needs(reg_flag);
  ingest
      ->add_flag("--register-causal", o->register_causal,
                 "with --register: each window's correction as it is found, in one pass (as a "
                 "live system must), instead of smoothing all windows' corrections before "
                 "integrating")
      ->needs(reg_flag);
  ingest
      ->add_option("--register-window", o->registration.window_pings,
                   "with --register: pings aligned together")
      ->needs(reg_flag)
      ->check(CLI::Range(1, 10000))
      ->capture_default_str();
  ingest
      ->add_option("--register-min-weight", o->registration.min_weight,
                   "with --register: align only to voxels of at least this weight (one "
                   "observation at the default sensor weight is 1)")
      ->needs(reg_flag)
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  ingest
      ->add_option("--register-sigma", o->registration.point_sigma_m,
                   "with --register: sigma of one point-to-surface residual, metres")
      ->needs(reg_flag)
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  ingest
      ->add_option("--register-walk", o->registration.q_pos_m,
                   "with --register: random walk of the correction, metres per sqrt(s)")
      ->needs(reg_flag)
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  auto boresight = std::make_shared<std::string>();
  ingest->add_option("--boresight", *boresight,
                     "X,Y,Z degrees: correct the multibeam's mounting by this rotation about "
                     "body x, y, z (strata slam estimates it)");
  ingest->callback([o, model, boresight] {
    o->beam_model = *model == "beam";
    if (!boresight->empty()) {
      const auto b = ParseBoresightDeg(*boresight);
      o->prep.boresight_rad = {b[0], b[1], b[2]};
    }
    RunIngest(*o);
  });

  struct VersionsOptions {
    std::string store;
    bool json = false, public_key = false, head = false;
  };
  auto vo = std::make_shared<VersionsOptions>();
  auto* versions = app.add_subcommand("versions", "List the versions of a store");
  versions->add_option("--store", vo->store, "store directory")->required();
  versions->add_flag("--json", vo->json, "as JSON");
  versions->add_flag("--public-key", vo->public_key,
                     "print the site's public key (PEM) instead, to publish for auditors");
  versions->add_flag("--head", vo->head,
                     "print the signed head (the latest version's id, hash, commit time and "
                     "signature) as JSON, for an auditor to keep and check with verify --head");
  versions->callback([vo] { RunVersions(vo->store, vo->json, vo->public_key, vo->head); });

  struct VerifyOptions {
    std::string store, pubkey, head;
  };
  auto so = std::make_shared<VerifyOptions>();
  auto* verify =
      app.add_subcommand("verify", "Check a store's hash chain, delta hashes and signatures");
  verify->add_option("--store", so->store, "store directory")->required();
  verify->add_option("--pubkey", so->pubkey, "the site's published public key (PEM)")
      ->check(CLI::ExistingFile);
  verify
      ->add_option("--head", so->head,
                   "a head kept from `versions --head` or GET /api/v1/head: fail if the "
                   "store no longer reaches it (a rollback or a rewritten history)")
      ->check(CLI::ExistingFile);
  verify->callback([so] { RunVerify(so->store, so->pubkey, so->head); });
}

}  // namespace strata::apps
