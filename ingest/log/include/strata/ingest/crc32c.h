/// @file crc32c.h
/// @brief CRC-32C (Castagnoli), as used by the log framing (RFC 3720 polynomial 0x1EDC6F41).
#pragma once

#include <cstddef>
#include <cstdint>

namespace strata::ingest {

/// CRC-32C of `size` bytes, continuing from `crc` (0 for a fresh checksum).
/// Uses the SSE4.2 instruction when the CPU has it, else slicing-by-8 tables.
/// Thread-safe.
uint32_t Crc32c(const void* data, size_t size, uint32_t crc = 0);

}  // namespace strata::ingest
