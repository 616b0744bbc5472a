#include "storage/space_codec.h"

#include <cstdint>
#include <cstring>
#include <vector>

namespace gaga {
namespace {

constexpr uint32_t kLimbSpaceMagic = 0x31534c47;        // "GLS1"
constexpr uint32_t kConstrainedSpaceMagic = 0x31534347;  // "GCS1"
constexpr uint32_t kTrunkSpaceMagic = 0x31535447;        // "GTS1"
constexpr uint32_t kConstrainedPairMagic = 0x31504347;   // "GCP1"

class Writer {
 public:
  template <typename T>
  void Put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    out_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  template <typename T>
  void PutVec(const std::vector<T>& v) {
    Put<uint64_t>(v.size());
    if (!v.empty()) out_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  std::string Take() { return std::move(out_); }

 private:
  std::string out_;
};

class Reader {
 public:
  explicit Reader(std::string_view in) : in_(in) {}
  template <typename T>
  bool Get(T* v) {
    if (in_.size() - pos_ < sizeof(T)) return false;
    std::memcpy(v, in_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return true;
  }
  template <typename T>
  bool GetVec(std::vector<T>* v) {
    uint64_t n = 0;
    if (!Get(&n) || n > (in_.size() - pos_) / sizeof(T)) return false;
    v->resize(n);
    if (n) std::memcpy(v->data(), in_.data() + pos_, n * sizeof(T));
    pos_ += n * sizeof(T);
    return true;
  }
  bool Done() const { return pos_ == in_.size(); }

 private:
  std::string_view in_;
  size_t pos_ = 0;
};

static_assert(std::endian::native == std::endian::little, "the blob format is little-endian");

}  // namespace

std::string EncodeLimbSpace(const LimbSpace& s) {
  Writer w;
  w.Put(kLimbSpaceMagic);
  w.Put<uint32_t>(static_cast<uint32_t>(s.grid.FdofCount()));
  for (const auto& v : s.grid.values) w.PutVec(v);
  std::vector<uint8_t> tr(s.grid.translational.begin(), s.grid.translational.end());
  w.PutVec(tr);
  w.PutVec(s.grid.strides);
  w.Put(s.grid.total);
  w.Put(s.hip_height_cm);
  w.Put(s.neutral_foot_x_cm);
  w.Put(s.sampling.angular_resolution_deg);
  w.Put(s.sampling.translational_resolution_cm);
  w.Put<int32_t>(static_cast<int32_t>(s.sampling.rule));
  w.PutVec(s.positions_cm);
  w.PutVec(s.angles_rad);
  return w.Take();
}

absl::Status DecodeLimbSpace(std::string_view bytes, LimbSpace* out) {
  Reader r(bytes);
  uint32_t magic = 0, nf = 0;
  int32_t rule = 0;
  LimbSpace s;
  bool ok = r.Get(&magic) && magic == kLimbSpaceMagic && r.Get(&nf) && nf < 64;
  if (ok) {
    s.grid.values.resize(nf);
    for (auto& v : s.grid.values) ok = ok && r.GetVec(&v);
  }
  std::vector<uint8_t> tr;
  ok = ok && r.GetVec(&tr) && r.GetVec(&s.grid.strides) && r.Get(&s.grid.total) && r.Get(&s.hip_height_cm) &&
       r.Get(&s.neutral_foot_x_cm) && r.Get(&s.sampling.angular_resolution_deg) &&
       r.Get(&s.sampling.translational_resolution_cm) && r.Get(&rule) && r.GetVec(&s.positions_cm) &&
       r.GetVec(&s.angles_rad) && r.Done();
  ok = ok && tr.size() == nf && s.grid.strides.size() == nf && s.positions_cm.size() == s.angles_rad.size() &&
       static_cast<int64_t>(s.positions_cm.size()) == 3 * s.grid.total && (rule == 0 || rule == 1);
  if (!ok) return absl::DataLossError("cache: malformed explored-space blob");
  s.grid.translational.assign(tr.begin(), tr.end());
  s.sampling.rule = static_cast<SamplingRule>(rule);
  *out = std::move(s);
  return absl::OkStatus();
}

std::string EncodeConstrainedSpace(const ConstrainedSpace& c) {
  Writer w;
  w.Put(kConstrainedSpaceMagic);
  const BoxGrid& g = c.grid;
  for (const Vec3* v : {&g.min_cm, &g.max_cm}) {
    w.Put(v->x), w.Put(v->y), w.Put(v->z);
  }
  w.Put(g.box_cm), w.Put<int32_t>(g.nx), w.Put<int32_t>(g.ny), w.Put<int32_t>(g.nz), w.Put(g.shift_x_cm);
  const GaitTiming& t = c.timing;
  w.Put(t.duty_factor), w.Put(t.step_length_cm), w.Put(t.stride_cm), w.Put(t.dual_support_cm), w.Put(t.swing_cm);
  w.Put(c.tolerance_rad), w.Put<int32_t>(c.swing_boxes), w.Put<int32_t>(c.dual_support_slices), w.Put(c.explored_count);
  w.PutVec(c.samples), w.PutVec(c.siblings), w.PutVec(c.sibling_rms_rad), w.PutVec(c.back);
  w.PutVec(c.slice_start), w.PutVec(c.slice_items), w.PutVec(c.box_min_rms_rad);
  return w.Take();
}

absl::Status DecodeConstrainedSpace(std::string_view bytes, ConstrainedSpace* out) {
  Reader r(bytes);
  ConstrainedSpace c;
  uint32_t magic = 0;
  int32_t nx = 0, ny = 0, nz = 0, swing = 0, ds = 0;
  BoxGrid& g = c.grid;
  GaitTiming& t = c.timing;
  bool ok = r.Get(&magic) && magic == kConstrainedSpaceMagic;
  for (Vec3* v : {&g.min_cm, &g.max_cm}) ok = ok && r.Get(&v->x) && r.Get(&v->y) && r.Get(&v->z);
  ok = ok && r.Get(&g.box_cm) && r.Get(&nx) && r.Get(&ny) && r.Get(&nz) && r.Get(&g.shift_x_cm) &&
       r.Get(&t.duty_factor) && r.Get(&t.step_length_cm) && r.Get(&t.stride_cm) && r.Get(&t.dual_support_cm) &&
       r.Get(&t.swing_cm) && r.Get(&c.tolerance_rad) && r.Get(&swing) && r.Get(&ds) && r.Get(&c.explored_count) &&
       r.GetVec(&c.samples) && r.GetVec(&c.siblings) && r.GetVec(&c.sibling_rms_rad) && r.GetVec(&c.back) &&
       r.GetVec(&c.slice_start) && r.GetVec(&c.slice_items) && r.GetVec(&c.box_min_rms_rad) && r.Done();
  ok = ok && nx > 0 && ny > 0 && nz > 0 && c.siblings.size() == c.samples.size() &&
       c.sibling_rms_rad.size() == c.samples.size() && c.slice_start.size() == static_cast<size_t>(nz) + 1 &&
       c.slice_items.size() == c.samples.size() &&
       c.box_min_rms_rad.size() == static_cast<size_t>(nx) * ny * nz;
  if (ok) {
    for (uint32_t b : c.back) ok = ok && b < c.samples.size();
    for (uint32_t i : c.slice_items) ok = ok && i < c.samples.size();
    ok = ok && (c.slice_start.empty() || c.slice_start.back() == c.slice_items.size());
  }
  if (!ok) return absl::DataLossError("cache: malformed constrained-space blob");
  g.nx = nx, g.ny = ny, g.nz = nz;
  c.swing_boxes = swing;
  c.dual_support_slices = ds;
  *out = std::move(c);
  return absl::OkStatus();
}

std::string EncodeTrunkSpace(const TrunkSpace& t) {
  Writer w;
  w.Put(kTrunkSpaceMagic);
  w.Put<int32_t>(t.ml_samples), w.Put<int32_t>(t.dv_samples), w.Put<int32_t>(t.vertebra_count);
  w.Put(t.length_cm), w.Put(t.p_HF0_cm.x), w.Put(t.p_HF0_cm.y), w.Put(t.p_HF0_cm.z), w.Put(t.max_reach_cm);
  w.PutVec(t.ml_value), w.PutVec(t.dv_value);
  std::vector<double> m;
  m.reserve(t.X_HF.size() * 12);
  for (const Transform& X : t.X_HF) {
    m.insert(m.end(), X.R.m.begin(), X.R.m.end());
    m.insert(m.end(), {X.p.x, X.p.y, X.p.z});
  }
  w.PutVec(m);
  return w.Take();
}

absl::Status DecodeTrunkSpace(std::string_view bytes, TrunkSpace* out) {
  Reader r(bytes);
  TrunkSpace t;
  uint32_t magic = 0;
  std::vector<double> m;
  bool ok = r.Get(&magic) && magic == kTrunkSpaceMagic && r.Get(&t.ml_samples) && r.Get(&t.dv_samples) &&
            r.Get(&t.vertebra_count) && r.Get(&t.length_cm) && r.Get(&t.p_HF0_cm.x) && r.Get(&t.p_HF0_cm.y) &&
            r.Get(&t.p_HF0_cm.z) && r.Get(&t.max_reach_cm) && r.GetVec(&t.ml_value) && r.GetVec(&t.dv_value) &&
            r.GetVec(&m) && r.Done();
  ok = ok && t.ml_samples > 0 && t.dv_samples > 0 && t.ml_value.size() == static_cast<size_t>(t.ml_samples) &&
       t.dv_value.size() == static_cast<size_t>(t.dv_samples) &&
       m.size() == static_cast<size_t>(t.ml_samples) * t.dv_samples * 12;
  if (!ok) return absl::DataLossError("cache: malformed trunk-space blob");
  t.X_HF.resize(m.size() / 12);
  for (size_t k = 0; k < t.X_HF.size(); ++k) {
    std::copy(m.begin() + 12 * k, m.begin() + 12 * k + 9, t.X_HF[k].R.m.begin());
    t.X_HF[k].p = {m[12 * k + 9], m[12 * k + 10], m[12 * k + 11]};
  }
  *out = std::move(t);
  return absl::OkStatus();
}

std::string EncodeConstrainedPair(const ConstrainedSpace& hind, const ConstrainedSpace& fore) {
  const std::string a = EncodeConstrainedSpace(hind), b = EncodeConstrainedSpace(fore);
  Writer w;
  w.Put(kConstrainedPairMagic);
  w.Put<uint64_t>(a.size());
  std::string out = w.Take();
  return out + a + b;
}

absl::Status DecodeConstrainedPair(std::string_view bytes, ConstrainedSpace* hind, ConstrainedSpace* fore) {
  Reader r(bytes);
  uint32_t magic = 0;
  uint64_t n = 0;
  constexpr size_t kHeader = sizeof(uint32_t) + sizeof(uint64_t);
  if (!(r.Get(&magic) && magic == kConstrainedPairMagic && r.Get(&n)) || n > bytes.size() - kHeader) {
    return absl::DataLossError("cache: malformed constrained-pair blob");
  }
  if (absl::Status s = DecodeConstrainedSpace(bytes.substr(kHeader, n), hind); !s.ok()) return s;
  return DecodeConstrainedSpace(bytes.substr(kHeader + n), fore);
}

}  // namespace gaga
