#include "core/ga.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/ga_ranges.h"

namespace gaga {

namespace {
__extension__ typedef unsigned __int128 Uint128;
uint64_t SplitMix64(uint64_t* x) {
  uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}
uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
}  // namespace

Rng::Rng(uint64_t seed) {
  uint64_t x = seed;
  for (uint64_t& s : s_) s = SplitMix64(&x);
}

uint64_t Rng::Next() {
  const uint64_t result = Rotl(s_[1] * 5, 7) * 9;
  const uint64_t t = s_[1] << 17;
  s_[2] ^= s_[0];
  s_[3] ^= s_[1];
  s_[1] ^= s_[2];
  s_[0] ^= s_[3];
  s_[2] ^= t;
  s_[3] = Rotl(s_[3], 45);
  return result;
}

// Lemire (2019): the high word of x * n is uniform in [0, n) once the low word
// is outside the short interval [0, 2^64 mod n).
uint64_t Rng::Below(uint64_t n) {
  Uint128 m = static_cast<Uint128>(Next()) * n;
  uint64_t low = static_cast<uint64_t>(m);
  if (low < n) {
    const uint64_t threshold = (0 - n) % n;
    while (low < threshold) {
      m = static_cast<Uint128>(Next()) * n;
      low = static_cast<uint64_t>(m);
    }
  }
  return static_cast<uint64_t>(m >> 64);
}

int IndexBits(uint64_t n) {
  int b = 0;
  while (b < 64 && (uint64_t{1} << b) < n) ++b;
  return b;
}

int ApplyCrossover(std::span<uint64_t> pop, int bits, double p, Rng& rng) {
  if (bits < 2 || p <= 0) return 0;
  const uint64_t n = pop.size();
  int count = 0;
  const uint64_t threshold = Rng::Threshold(p);
  for (size_t i = 0; i < n; ++i) {
    if (!rng.ChanceBelow(threshold)) continue;
    const size_t j = rng.Below(n);
    const int cut = 1 + static_cast<int>(rng.Below(static_cast<uint64_t>(bits - 1)));
    const uint64_t low = (uint64_t{1} << cut) - 1;
    const uint64_t a = pop[i], b = pop[j];
    pop[i] = (b & low) | (a & ~low);
    pop[j] = (a & low) | (b & ~low);
    ++count;
  }
  return count;
}

Mutation::Mutation(double q, int64_t bits_per_population, Rng& rng)
    : q_(q), log1mq_(q < 1.0 && q > 0.0 ? std::log1p(-q) : 0.0), stream_(bits_per_population), pending_(0) {
  pending_ = NextGap(rng);
}

// Geometric gap: floor(log(u) / log(1 - q)) failures before the next success.
int64_t Mutation::NextGap(Rng& rng) const {
  if (q_ >= 1.0) return 0;
  if (q_ <= 0.0) return stream_;
  const double u = 1.0 - rng.Uniform();  // (0, 1]
  const double g = std::floor(std::log(u) / log1mq_);
  // Long gaps carry over into later calls (Apply keeps the remainder); cap
  // only against overflow.
  constexpr double kCap = 4.0e18;
  return g >= kCap ? static_cast<int64_t>(kCap) : static_cast<int64_t>(g);
}

int64_t Mutation::Apply(std::span<uint64_t> pop, int bits, Rng& rng) {
  if (q_ <= 0.0 || bits <= 0) return 0;
  int64_t flips = 0;
  int64_t pos = pending_;
  while (pos < stream_) {
    pop[pos / bits] ^= uint64_t{1} << (pos % bits);
    ++flips;
    pos += 1 + NextGap(rng);
  }
  pending_ = pos - stream_;
  return flips;
}

int64_t ApplyTournament(std::span<const uint64_t> pop, std::span<const double> fit, double p_fitter, Rng& rng,
                        std::span<uint64_t> next, int64_t* contested, std::span<double> next_fit) {
  const uint64_t n = pop.size();
  int64_t fitter_picks = 0, pairs = 0;
  const uint64_t threshold = Rng::Threshold(p_fitter);
  for (size_t i = 0; i < n; ++i) {
    const size_t j = rng.Below(n);
    const bool i_fitter = fit[i] >= fit[j];
    const bool pick_fitter = rng.ChanceBelow(threshold);
    const size_t k = (i_fitter == pick_fitter) ? i : j;
    next[i] = pop[k];
    if (!next_fit.empty()) next_fit[i] = fit[k];
    if (fit[i] != fit[j]) {
      ++pairs;
      fitter_picks += pick_fitter;
    }
  }
  if (contested) *contested = pairs;
  return fitter_picks;
}

absl::Status ValidateGaParams(const GaParams& p, int bits) {
  auto out_of = [](const ParamRange& r) { return absl::InvalidArgumentError(r.OutOfRange(kGaPrefix)); };
  if (!kGaPopulation.Contains(p.population)) return out_of(kGaPopulation);
  if (!kGaIterations.Contains(p.iterations)) return out_of(kGaIterations);
  if (!kGaCrossover.Contains(p.crossover)) return out_of(kGaCrossover);
  if (!kGaTournamentProbability.Contains(p.tournament)) return out_of(kGaTournamentProbability);
  if (!kGaMutation.Contains(p.mutation)) return out_of(kGaMutation);
  if (!kGaStopAfterStaleIterations.Contains(p.stop_after_stale_iterations)) return out_of(kGaStopAfterStaleIterations);
  if (bits < 1 || bits > 64) {
    return absl::FailedPreconditionError(absl::StrCat("find path: a candidate needs ", bits,
                                                      " bits; the search space must need 1..64 bits"));
  }
  return absl::OkStatus();
}

absl::StatusOr<BipedProblem> BipedProblem::Build(const LimbSpace& space, const ConstrainedSpace& cs,
                                                 const FitnessWeights& w, double target_height_cm,
                                                 double sagittal_x_cm) {
  BipedProblem p;
  p.cs_ = &cs;
  p.fdofs_ = space.grid.FdofCount();
  p.dual_slices_ = cs.dual_support_slices;
  p.nz_ = cs.grid.nz;
  const double L = cs.timing.step_length_cm;
  p.fdof_scale_ = L * w.fdof;
  p.bits_rd_ = IndexBits(cs.back.size());
  p.back_mod_magic_ = ~uint64_t{0} / cs.back.size() + 1;
  p.bits_rlu_ = IndexBits(static_cast<uint64_t>(cs.MaxSliceCount()));
  if (p.bits() < 1 || p.bits() > 64) {
    return absl::FailedPreconditionError("find path: the constrained space has a single candidate or needs > 64 bits");
  }
  const size_t m = cs.samples.size();
  p.record_ = kFdofAt + p.fdofs_;
  p.records_.resize(m * p.record_);
  // Per-sample body terms of §8: L (wp |p| + wy |y| + wr |r|) + wv |y_pos - H| + wl |x - x_s|.
  for (size_t i = 0; i < m; ++i) {
    const size_t s = cs.samples[i];
    const float* a = &space.angles_rad[3 * s];
    const float* x = &space.positions_cm[3 * s];
    float* rec = &p.records_[i * p.record_];
    float* t = rec + 1;
    t[0] = static_cast<float>(L * w.pitch * std::fabs(a[0]));
    t[1] = static_cast<float>(L * w.yaw * std::fabs(a[1]));
    t[2] = static_cast<float>(L * w.roll * std::fabs(a[2]));
    t[3] = static_cast<float>(w.vertical * std::fabs(x[1] - target_height_cm));
    t[4] = static_cast<float>(w.lateral * std::fabs(x[0] + cs.grid.shift_x_cm - sagittal_x_cm));
    rec[0] = t[0] + t[1] + t[2] + t[3] + t[4];
    for (int f = 0; f < p.fdofs_; ++f) rec[kFdofAt + f] = static_cast<float>(space.grid.Value(f, static_cast<int64_t>(s)));
  }
  p.back_.resize(cs.back.size());
  for (size_t i = 0; i < cs.back.size(); ++i) {
    BackEntry& e = p.back_[i];
    e.rd = cs.back[i];
    const int z = cs.grid.Coord(2, space.positions_cm[3 * static_cast<size_t>(cs.samples[e.rd]) + 2]) + p.dual_slices_;
    e.rlu_start = z < p.nz_ ? cs.slice_start[z] : 0;
    e.rlu_count = z < p.nz_ ? cs.slice_start[z + 1] - cs.slice_start[z] : 0;
    e.pad = 0;
    e.rlu_magic = e.rlu_count ? ~uint64_t{0} / e.rlu_count + 1 : 0;
  }
  return p;
}

namespace {
// a mod d for a, d < 2^32 without a division (Lemire, Kaser, Kurz 2019), with
// magic = ~0 / d + 1.
inline uint64_t FastMod(uint64_t a, uint64_t magic, uint64_t d) {
  return static_cast<uint64_t>((static_cast<Uint128>(magic * a) * d) >> 64);
}
}  // namespace

BipedProblem::Pair BipedProblem::Decode(uint64_t c) const {
  const uint64_t rlu_mask = bits_rlu_ >= 64 ? ~uint64_t{0} : (uint64_t{1} << bits_rlu_) - 1;
  const uint64_t rd_raw = c >> bits_rlu_, rlu_raw = c & rlu_mask;
  const uint64_t n_back = back_.size();
  const uint64_t rd_index = bits_rd_ <= 32 ? FastMod(rd_raw, back_mod_magic_, n_back) : rd_raw % n_back;
  const BackEntry& e = back_[rd_index];
  Pair pair;
  pair.rd = e.rd;
  if (e.rlu_count == 0) return pair;
  const uint64_t k = bits_rlu_ <= 32 ? FastMod(rlu_raw, e.rlu_magic, e.rlu_count) : rlu_raw % e.rlu_count;
  pair.rlu = cs_->slice_items[e.rlu_start + k];
  return pair;
}

double BipedProblem::Fitness(uint64_t c) const {
  const Pair pair = Decode(c);
  if (pair.rlu == kNoSample) return 0.0;
  return 1.0 / (1.0 + PairError(Record(pair.rd), Record(pair.rlu)));
}

const std::vector<uint32_t>& BipedProblem::rlu_items() const { return cs_->slice_items; }

const char* SearchStopName(SearchStop stop) {
  switch (stop) {
    case SearchStop::kIterations:
      return "iterations";
    case SearchStop::kStale:
      return "stale";
    case SearchStop::kExact:
      return "exact";
  }
  return "iterations";
}

ErrorTerms BipedProblem::Terms(Pair pair) const {
  ErrorTerms t;
  if (pair.rlu == kNoSample) return t;
  const float* a = &records_[static_cast<size_t>(pair.rd) * record_];
  const float* b = &records_[static_cast<size_t>(pair.rlu) * record_];
  t.pitch = a[1] + b[1];
  t.yaw = a[2] + b[2];
  t.roll = a[3] + b[3];
  t.vertical = a[4] + b[4];
  t.lateral = a[5] + b[5];
  float df = 0;
  for (int f = kFdofAt; f < kFdofAt + fdofs_; ++f) df += std::fabs(a[f] - b[f]);
  t.fdof = fdof_scale_ * df;
  return t;
}

}  // namespace gaga
