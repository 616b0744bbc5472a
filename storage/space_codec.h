// Binary encodings of the cached stage outputs: the explored LimbSpace and the
// ConstrainedSpace. Little-endian, versioned, length-checked; decoding a
// truncated or foreign blob is DATA_LOSS, never a crash.
// Thread safety: pure functions.
#ifndef GAGA_STORAGE_SPACE_CODEC_H_
#define GAGA_STORAGE_SPACE_CODEC_H_

#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "core/explore.h"
#include "core/organize.h"
#include "core/trunk.h"

namespace gaga {

std::string EncodeLimbSpace(const LimbSpace& space);
absl::Status DecodeLimbSpace(std::string_view bytes, LimbSpace* out);

std::string EncodeConstrainedSpace(const ConstrainedSpace& cs);
absl::Status DecodeConstrainedSpace(std::string_view bytes, ConstrainedSpace* out);

// The trunk space (its sample transforms and grid).
std::string EncodeTrunkSpace(const TrunkSpace& trunk);
absl::Status DecodeTrunkSpace(std::string_view bytes, TrunkSpace* out);

// The hind and fore constrained spaces after the trunk constraint, one blob.
std::string EncodeConstrainedPair(const ConstrainedSpace& hind, const ConstrainedSpace& fore);
absl::Status DecodeConstrainedPair(std::string_view bytes, ConstrainedSpace* hind, ConstrainedSpace* fore);

}  // namespace gaga

#endif  // GAGA_STORAGE_SPACE_CODEC_H_
