// Log format throughput: CRC-32C, frame encode, streaming read.
#include <benchmark/benchmark.h>

#include <vector>

#include "strata/ingest/crc32c.h"
#include "strata/ingest/log_reader.h"
#include "strata/ingest/log_sample.h"
#include "strata/ingest/log_writer.h"

namespace {

using namespace strata;

void BM_Crc32c(benchmark::State& state) {
  std::vector<uint8_t> data(state.range(0), 0x5A);
  for (auto _ : state) benchmark::DoNotOptimize(ingest::Crc32c(data.data(), data.size()));
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations()) * state.range(0));
}
BENCHMARK(BM_Crc32c)->Arg(64)->Arg(6000)->Arg(1 << 20);

std::vector<proto::LogRecord> TenSeconds() {
  std::vector<proto::LogRecord> v;
  ingest::ForEachSampleRecord(10.0, [&](const proto::LogRecord& r) { v.push_back(r); });
  return v;
}

void BM_EncodeLog(benchmark::State& state) {
  const auto records = TenSeconds();
  const auto header = ingest::SampleHeader();
  size_t bytes = 0;
  for (auto _ : state) {
    const std::string log = ingest::EncodeLog(header, records);
    bytes += log.size();
    benchmark::DoNotOptimize(log.data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(bytes));
}
BENCHMARK(BM_EncodeLog)->Unit(benchmark::kMillisecond);

void BM_ReadLog(benchmark::State& state) {
  const std::string log = ingest::EncodeLog(ingest::SampleHeader(), TenSeconds());
  for (auto _ : state) {
    auto reader = ingest::LogReader::FromBytes(log);
    proto::LogRecord r;
    size_t n = 0;
    while (*(*reader)->Next(r)) ++n;
    benchmark::DoNotOptimize(n);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * log.size()));
}
BENCHMARK(BM_ReadLog)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
