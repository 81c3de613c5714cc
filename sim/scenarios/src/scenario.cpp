#include "autoshaper/scenarios/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <stdexcept>

#include <fmt/format.h>

#include "autoshaper/can_io/candump.hpp"
#include "detail.hpp"

namespace autoshaper::scenarios {

namespace detail {

std::mt19937_64 stream(std::uint64_t seed, Stream purpose, std::size_t index) {
  std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32),
                    static_cast<std::uint32_t>(purpose), static_cast<std::uint32_t>(index)};
  return std::mt19937_64(seq);
}

MovePlan plan_moves(const MotionProgram& p, std::uint64_t seed, std::size_t axis_index) {
  std::mt19937_64 rng = stream(seed, Stream::motion, axis_index);
  std::uniform_real_distribution<double> where(p.travel_min_m, p.travel_max_m);
  MovePlan plan;
  plan.start_position_m = p.start_position_m;
  double t = p.lead_in_s, at = p.start_position_m;
  for (int i = 0; i < p.move_count; ++i) {
    double target = 0.0;
    if (p.random_targets) {
      // Rejection keeps the distribution uniform away from the last position.
      for (int tries = 0; tries < 1000; ++tries) {
        target = where(rng);
        if (std::abs(target - at) >= p.min_distance_m) break;
      }
    } else {
      target = p.targets_m[static_cast<std::size_t>(i) % p.targets_m.size()];
    }
    sim::PointToPointMove move(at, target, p.profile, p.limits);
    plan.moves.push_back({t, move});
    t += move.duration_s() + p.rest_s;
    at = target;
  }
  plan.end_s = t + p.tail_s;
  return plan;
}

double MovePlan::position(double t) const {
  // The last move that started at or before t (moves do not overlap).
  auto it = std::upper_bound(moves.begin(), moves.end(), t,
                             [](double tt, const TimedMove& m) { return tt < m.start_s; });
  if (it == moves.begin()) return start_position_m;
  --it;
  return it->move.position(t - it->start_s);
}

ReferenceSample GridReference::operator()(double t) const {
  // Knot k (value targets[k]) at time (k + delay) T: the drive reaches a set-point `delay`
  // periods after the SYNC whose RPDO carried it, and interpolates linearly.
  const double u = t / period_s - static_cast<double>(delay_cycles);
  const std::size_t n = counts->size();
  auto value = [&](std::int64_t k) {
    k = std::clamp<std::int64_t>(k, 0, static_cast<std::int64_t>(n) - 1);
    return static_cast<double>((*counts)[static_cast<std::size_t>(k)]) * resolution_m;
  };
  const double fk = std::floor(u);
  const auto k = static_cast<std::int64_t>(fk);
  const double frac = u - fk;
  const double v0 = value(k), v1 = value(k + 1), vm = value(k - 1);
  ReferenceSample r;
  r.position_m = v0 + frac * (v1 - v0);
  r.velocity_m_s = (v1 - v0) / period_s;
  r.acceleration_m_s2 = ((v1 - v0) - (v0 - vm)) / (period_s * period_s);
  return r;
}

std::vector<std::int32_t> target_counts(const MovePlan& plan, double resolution_m, double period_s,
                                        std::uint64_t cycles) {
  std::vector<std::int32_t> out(cycles);
  for (std::uint64_t k = 0; k < cycles; ++k) {
    out[k] = static_cast<std::int32_t>(
        std::llround(plan.position(static_cast<double>(k) * period_s) / resolution_m));
  }
  return out;
}

double frame_duration_s(std::size_t len, double bitrate_bps) {
  // Nominal bits of a standard data frame with the 3-bit interframe space; bit stuffing
  // (up to ~20 % more) is left out.
  return (47.0 + 8.0 * static_cast<double>(len)) / bitrate_bps;
}

}  // namespace detail

using detail::Stream;

double Scenario::duration_s() const {
  double end = 0.0;
  for (std::size_t i = 0; i < axes.size(); ++i)
    end = std::max(end, detail::plan_moves(axes[i].motion, seed, i).end_s);
  return end;
}

bool Scenario::is_valid(std::string* error) const {
  auto fail = [&](std::string message) {
    if (error) *error = std::move(message);
    return false;
  };
  auto finite_nonneg = [](double v) { return std::isfinite(v) && v >= 0.0; };
  if (axes.empty()) return fail("a scenario needs at least one axis");
  const BusTiming& b = bus;
  if (!(std::isfinite(b.sync_period_s) && b.sync_period_s >= 2.5e-4 - 1e-12 &&
        b.sync_period_s <= 0.04 + 1e-12)) {
    return fail(
        fmt::format("bus.sync_period_s must be in [0.00025, 0.04], got {}", b.sync_period_s));
  }
  if (!finite_nonneg(b.sync_jitter_s) || 3.0 * b.sync_jitter_s > 0.25 * b.sync_period_s) {
    return fail(fmt::format("bus.sync_jitter_s must be >= 0 with 3σ under a quarter period, got {}",
                            b.sync_jitter_s));
  }
  if (!finite_nonneg(b.interface_offset_s)) return fail("bus.interface_offset_s must be >= 0");
  if (!finite_nonneg(b.tpdo_latency_min_s) || !std::isfinite(b.tpdo_latency_max_s) ||
      b.tpdo_latency_max_s < b.tpdo_latency_min_s) {
    return fail(
        fmt::format("bus.tpdo_latency_min_s/max_s must satisfy 0 <= min <= max, got {} / {}",
                    b.tpdo_latency_min_s, b.tpdo_latency_max_s));
  }
  if (b.tpdo_latency_max_s > 0.8 * b.sync_period_s) {
    return fail(fmt::format("bus.tpdo_latency_max_s {} must be under 0.8 SYNC periods",
                            b.tpdo_latency_max_s));
  }
  if (!finite_nonneg(b.rpdo_latency_s) || b.rpdo_latency_s > 0.5 * b.sync_period_s) {
    return fail("bus.rpdo_latency_s must be in [0, half a SYNC period]");
  }
  if (!(std::isfinite(b.bitrate_bps) && b.bitrate_bps >= 1e4 && b.bitrate_bps <= 1e6)) {
    return fail(fmt::format("bus.bitrate_bps must be in [1e4, 1e6], got {}", b.bitrate_bps));
  }
  if (!finite_nonneg(b.host_batch_s) || b.host_batch_s > 0.1)
    return fail("bus.host_batch_s must be in [0, 0.1]");
  if (!(std::isfinite(b.capture_loss_probability) && b.capture_loss_probability >= 0.0 &&
        b.capture_loss_probability <= 0.5)) {
    return fail(fmt::format("bus.capture_loss_probability must be in [0, 0.5], got {}",
                            b.capture_loss_probability));
  }
  if (b.sync_counter_overflow != 0 &&
      (b.sync_counter_overflow < 2 || b.sync_counter_overflow > 240)) {
    return fail(fmt::format("bus.sync_counter_overflow must be 0 or 2..240, got {}",
                            b.sync_counter_overflow));
  }
  if (b.epoch_s < 0) return fail("bus.epoch_s must be >= 0");
  std::map<std::string, double> bits_per_cycle;
  std::set<std::pair<std::string, int>> seen;
  for (std::size_t i = 0; i < axes.size(); ++i) {
    const AxisScenario& a = axes[i];
    const std::string where = fmt::format("axis {} ({} node {}): ", i + 1, a.interface, a.node);
    if (a.interface.empty() || a.interface.size() > 15 ||
        std::any_of(a.interface.begin(), a.interface.end(),
                    [](char c) { return c <= ' ' || c > '~'; })) {
      return fail(where + "interface must be 1-15 printable characters without spaces");
    }
    if (a.node < 1 || a.node > 127) return fail(where + "node must be in 1..127");
    if (!seen.insert({a.interface, a.node}).second)
      return fail(where + "the node appears twice on this interface");
    std::string e;
    if (!a.mechanics.is_valid(&e)) return fail(where + e);
    const MotionProgram& m = a.motion;
    if (m.move_count < 0) return fail(where + "motion.move_count must be >= 0");
    if (!m.limits.is_valid(m.profile, &e)) return fail(where + "motion.limits: " + e);
    if (!m.random_targets && m.move_count > 0 && m.targets_m.empty())
      return fail(where + "motion.targets_m is empty");
    for (double t : m.targets_m) {
      if (!std::isfinite(t)) return fail(where + "motion.targets_m must be finite");
    }
    if (!std::isfinite(m.start_position_m))
      return fail(where + "motion.start_position_m must be finite");
    if (m.random_targets && !(std::isfinite(m.travel_min_m) && std::isfinite(m.travel_max_m) &&
                              m.travel_max_m > m.travel_min_m && finite_nonneg(m.min_distance_m) &&
                              m.min_distance_m < 0.5 * (m.travel_max_m - m.travel_min_m))) {
      return fail(where +
                  "motion: random targets need travel_min_m < travel_max_m and min_distance_m "
                  "under half the travel");
    }
    if (!finite_nonneg(m.rest_s) || !finite_nonneg(m.lead_in_s) || !finite_nonneg(m.tail_s)) {
      return fail(where + "motion.rest_s, lead_in_s and tail_s must be >= 0");
    }
    const MeasurementModel& q = a.measurement;
    if (!(std::isfinite(q.resolution_m) && q.resolution_m > 0.0))
      return fail(where + "measurement.resolution_m must be > 0");
    if (!finite_nonneg(q.white_noise_m) || !finite_nonneg(q.ar1_noise_m) ||
        !finite_nonneg(q.floor_vibration_m) || !finite_nonneg(q.drift_wander_m)) {
      return fail(where + "measurement: noise, vibration and wander amplitudes must be >= 0");
    }
    if (!(std::isfinite(q.ar1_phi) && q.ar1_phi > -1.0 && q.ar1_phi < 1.0)) {
      return fail(where + fmt::format("measurement.ar1_phi must be in (-1, 1), got {}", q.ar1_phi));
    }
    if (!(std::isfinite(q.floor_vibration_hz) && q.floor_vibration_hz > 0.0))
      return fail(where + "measurement.floor_vibration_hz must be > 0");
    if (!std::isfinite(q.drift_m_per_s))
      return fail(where + "measurement.drift_m_per_s must be finite");
    if (!(std::isfinite(q.drift_wander_period_s) && q.drift_wander_period_s > 0.0))
      return fail(where + "measurement.drift_wander_period_s must be > 0");
    if (!finite_nonneg(a.tpdo_extra_latency_s) ||
        b.tpdo_latency_max_s + a.tpdo_extra_latency_s > 0.8 * b.sync_period_s) {
      return fail(where +
                  "tpdo_extra_latency_s must be >= 0 and keep the latency under 0.8 SYNC periods");
    }
    if (a.drive_delay_cycles < 0 || a.drive_delay_cycles > 4)
      return fail(where + "drive_delay_cycles must be in 0..4");
    if (!finite_nonneg(a.sample_offset_s) || a.sample_offset_s > 0.5 * b.sync_period_s) {
      return fail(where + "sample_offset_s must be in [0, half a SYNC period]");
    }
    double& bits = bits_per_cycle[a.interface];
    bits += 47.0 + 8 * 6 + 47.0 + 8 * 6 + (a.following_error_pdo ? 47.0 + 8 * 4 : 0.0);
  }
  for (auto& [iface, bits] : bits_per_cycle) {
    const double load =
        (bits + 47.0 + (b.sync_counter_overflow ? 8.0 : 0.0)) / b.bitrate_bps / b.sync_period_s;
    if (load > 0.97) {
      return fail(fmt::format(
          "bus {} would be {:.0f} % loaded at this SYNC period and bitrate (at most 97 %)", iface,
          100 * load));
    }
  }
  return true;
}

bool NodeTruth::identifiable() const {
  return std::any_of(modes.begin(), modes.end(), [](const ModeTruth& m) { return m.identifiable; });
}

// ---------------------------------------------------------------------------- generation

namespace {

struct Pending {
  CapturedFrame frame;
  double ready_s = 0.0;
  std::uint32_t id = 0;
};

void put_i32(std::uint8_t* p, std::int32_t v) {
  const auto u = static_cast<std::uint32_t>(v);
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(u >> (8 * i));
}
void put_u16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}

std::int32_t saturate_i32(double v) {
  if (!(v == v)) return 0;
  if (v >= 2147483647.0) return std::numeric_limits<std::int32_t>::max();
  if (v <= -2147483648.0) return std::numeric_limits<std::int32_t>::min();
  return static_cast<std::int32_t>(std::llround(v));
}

// The measurement chain of one axis: noise, floor vibration, drift, quantization.
class Measurement {
 public:
  Measurement(const MeasurementModel& m, std::uint64_t seed, std::size_t index)
      : m_(m), rng_(detail::stream(seed, Stream::noise, index)) {
    std::uniform_real_distribution<double> phase(0.0, 2.0 * std::numbers::pi);
    floor_phase_ = phase(rng_);
    wander_phase_ = phase(rng_);
    ar_ = m_.ar1_noise_m * normal_(rng_);  // stationary start
  }
  std::int32_t counts(double y, double t) {
    const double white = m_.white_noise_m > 0.0 ? m_.white_noise_m * normal_(rng_) : 0.0;
    if (m_.ar1_noise_m > 0.0) {
      ar_ = m_.ar1_phi * ar_ +
            m_.ar1_noise_m * std::sqrt(1.0 - m_.ar1_phi * m_.ar1_phi) * normal_(rng_);
    }
    const double floor =
        m_.floor_vibration_m *
        std::sin(2.0 * std::numbers::pi * m_.floor_vibration_hz * t + floor_phase_);
    const double drift =
        m_.drift_m_per_s * t +
        m_.drift_wander_m *
            std::sin(2.0 * std::numbers::pi * t / m_.drift_wander_period_s + wander_phase_);
    return saturate_i32((y + white + ar_ + floor + drift) / m_.resolution_m);
  }

 private:
  MeasurementModel m_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  double floor_phase_ = 0.0, wander_phase_ = 0.0, ar_ = 0.0;
};

struct AxisRun {
  const AxisScenario* spec = nullptr;
  std::size_t bus = 0;
  std::vector<std::int32_t> targets;
  detail::GridReference reference;
  std::unique_ptr<ServoAxis> axis;
  std::unique_ptr<Measurement> measurement;
  std::int32_t last_target = 0;
};

struct BusRun {
  std::string name;
  std::size_t index = 0;
  double free_at_s = -1.0;  // the bus is busy until then
  std::mt19937_64 sync_rng, latency_rng, loss_rng;
};

}  // namespace

GenerationStats generate(const Scenario& s, const std::function<void(const CapturedFrame&)>& sink) {
  std::string error;
  if (!s.is_valid(&error)) throw std::invalid_argument("scenario " + s.name + ": " + error);
  const BusTiming& b = s.bus;
  const double T = b.sync_period_s;
  const double duration = s.duration_s();
  const auto cycles = static_cast<std::uint64_t>(std::ceil(duration / T)) + 1;

  std::vector<BusRun> buses;
  std::vector<AxisRun> axes(s.axes.size());
  for (std::size_t i = 0; i < s.axes.size(); ++i) {
    const AxisScenario& a = s.axes[i];
    auto it = std::find_if(buses.begin(), buses.end(),
                           [&](const BusRun& r) { return r.name == a.interface; });
    if (it == buses.end()) {
      BusRun r;
      r.name = a.interface;
      r.index = buses.size();
      r.sync_rng = detail::stream(s.seed, Stream::sync_jitter, r.index);
      r.latency_rng = detail::stream(s.seed, Stream::latency, r.index);
      r.loss_rng = detail::stream(s.seed, Stream::loss, r.index);
      buses.push_back(std::move(r));
      it = buses.end() - 1;
    }
    AxisRun& run = axes[i];
    run.spec = &a;
    run.bus = it->index;
    const detail::MovePlan plan = detail::plan_moves(a.motion, s.seed, i);
    run.targets = detail::target_counts(plan, a.measurement.resolution_m, T, cycles);
    run.reference =
        detail::GridReference{&run.targets, T, a.measurement.resolution_m, a.drive_delay_cycles};
    run.axis = std::make_unique<ServoAxis>(
        a.mechanics, static_cast<double>(run.targets.front()) * a.measurement.resolution_m);
    run.measurement = std::make_unique<Measurement>(a.measurement, s.seed, i);
  }

  GenerationStats stats;
  stats.duration_s = duration;
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const std::int64_t epoch_ns = b.epoch_s * 1'000'000'000;
  const std::int64_t stamp_ns = std::max<std::int64_t>(1000, std::llround(b.host_batch_s * 1e9));
  std::vector<Pending> pending;
  std::vector<CapturedFrame> out;  // frames in bus order, awaiting the log
  std::vector<CapturedFrame> carry;

  for (std::uint64_t k = 0; k < cycles; ++k) {
    const double nominal = static_cast<double>(k) * T;
    for (BusRun& bus : buses) {
      pending.clear();
      double jitter = b.sync_jitter_s > 0.0
                          ? b.sync_jitter_s * std::clamp(normal(bus.sync_rng), -3.0, 3.0)
                          : 0.0;
      const double sync_ready =
          nominal + static_cast<double>(bus.index) * b.interface_offset_s + jitter;
      // The SYNC has the highest priority: it goes as soon as the bus is free.
      const std::uint8_t sync_len = b.sync_counter_overflow ? 1 : 0;
      const double sync_start = std::max(sync_ready, bus.free_at_s);
      const double sync_end = sync_start + detail::frame_duration_s(sync_len, b.bitrate_bps);
      bus.free_at_s = sync_end;
      {
        Pending p;
        p.id = 0x080;
        p.ready_s = sync_ready;
        p.frame.kind = FrameKind::sync;
        p.frame.len = sync_len;
        if (sync_len)
          p.frame.data[0] = static_cast<std::uint8_t>(
              1 + k % static_cast<std::uint64_t>(b.sync_counter_overflow));
        p.frame.bus_time_s = sync_end;
        p.frame.sync_time_s = sync_end;
        p.frame.interface = bus.name;
        p.frame.cycle = k;
        pending.push_back(p);  // already placed
      }
      for (AxisRun& a : axes) {
        if (a.bus != bus.index) continue;
        const AxisScenario& spec = *a.spec;
        const auto node = static_cast<std::uint32_t>(spec.node);
        // The drive latches its position at the SYNC it received.
        const double t_sample = sync_end + spec.sample_offset_s;
        ReferenceFunction ref = [&a](double t) { return a.reference(t); };
        a.axis->advance_to(t_sample, ref);
        const double y = a.axis->load_position_at(t_sample, ref);
        const std::int32_t counts = a.measurement->counts(y, t_sample);
        const ReferenceSample demand = a.reference(t_sample);
        const std::int32_t demand_counts =
            saturate_i32(demand.position_m / spec.measurement.resolution_m);
        const std::int32_t target = a.targets[k];
        const bool at_rest = demand_counts == target && (k == 0 || a.targets[k - 1] == target);
        const auto status = static_cast<std::uint16_t>(0x0237 | (at_rest ? 0x0400 : 0));

        Pending rpdo;
        rpdo.id = 0x200 + node;
        rpdo.ready_s = sync_ready + b.rpdo_latency_s;
        rpdo.frame.kind = FrameKind::rpdo1;
        rpdo.frame.len = 6;
        put_u16(rpdo.frame.data, 0x000F);
        put_i32(rpdo.frame.data + 2, target);
        Pending tpdo1;
        tpdo1.id = 0x180 + node;
        tpdo1.ready_s = sync_end + spec.tpdo_extra_latency_s + b.tpdo_latency_min_s +
                        (b.tpdo_latency_max_s - b.tpdo_latency_min_s) * unit(bus.latency_rng);
        tpdo1.frame.kind = FrameKind::tpdo1;
        tpdo1.frame.len = 6;
        tpdo1.frame.sample_time_s = t_sample;
        tpdo1.frame.load_position_m = y;
        put_u16(tpdo1.frame.data, status);
        put_i32(tpdo1.frame.data + 2, counts);
        for (Pending* p : {&rpdo, &tpdo1}) {
          p->frame.node = spec.node;
          p->frame.interface = bus.name;
          p->frame.cycle = k;
          p->frame.sync_time_s = sync_end;
          pending.push_back(*p);
        }
        if (spec.following_error_pdo) {
          Pending tpdo2 = tpdo1;
          tpdo2.id = 0x280 + node;
          tpdo2.frame.kind = FrameKind::tpdo2;
          tpdo2.frame.len = 4;
          tpdo2.frame.load_position_m = 0.0;
          put_i32(tpdo2.frame.data,
                  saturate_i32(static_cast<double>(demand_counts) - static_cast<double>(counts)));
          pending.push_back(tpdo2);
        }
        a.last_target = target;
      }
      // Arbitration: whenever the bus is free, the ready frame with the lowest id goes.
      std::vector<bool> sent(pending.size(), false);
      sent[0] = true;
      out.push_back(pending[0].frame);
      for (std::size_t done = 1; done < pending.size(); ++done) {
        double t = bus.free_at_s;
        std::size_t best = pending.size();
        double earliest = std::numeric_limits<double>::infinity();
        for (std::size_t j = 1; j < pending.size(); ++j) {
          if (!sent[j]) earliest = std::min(earliest, pending[j].ready_s);
        }
        t = std::max(t, earliest);
        for (std::size_t j = 1; j < pending.size(); ++j) {
          if (sent[j] || pending[j].ready_s > t) continue;
          if (best == pending.size() || pending[j].id < pending[best].id) best = j;
        }
        sent[best] = true;
        CapturedFrame f = pending[best].frame;
        f.bus_time_s = t + detail::frame_duration_s(f.len, b.bitrate_bps);
        bus.free_at_s = f.bus_time_s;
        out.push_back(f);
      }
    }
    // Capture: loss and the host's timestamps.
    for (CapturedFrame& f : out) {
      auto& bus = *std::find_if(buses.begin(), buses.end(),
                                [&](const BusRun& r) { return r.name == f.interface; });
      f.lost = b.capture_loss_probability > 0.0 && unit(bus.loss_rng) < b.capture_loss_probability;
      const double true_ns = static_cast<double>(epoch_ns) + f.bus_time_s * 1e9;
      // Rounded up: an adapter cannot stamp a frame before it arrived.
      const auto whole =
          static_cast<std::int64_t>(std::ceil(true_ns / static_cast<double>(stamp_ns) - 1e-9));
      f.logged_ns = whole * stamp_ns;
      ++stats.frames;
      if (f.lost) ++stats.frames_lost;
      carry.push_back(f);
    }
    out.clear();
    // Emit what cannot be overtaken by the next cycle's frames.
    const double next = static_cast<double>(k + 1) * T - 3.0 * b.sync_jitter_s;
    std::stable_sort(carry.begin(), carry.end(),
                     [](const CapturedFrame& x, const CapturedFrame& y) {
                       return x.logged_ns != y.logged_ns ? x.logged_ns < y.logged_ns
                                                         : x.bus_time_s < y.bus_time_s;
                     });
    std::size_t emit = 0;
    const bool last = k + 1 == cycles;
    while (emit < carry.size() && (last || carry[emit].bus_time_s < next)) ++emit;
    for (std::size_t j = 0; j < emit; ++j) sink(carry[j]);
    carry.erase(carry.begin(), carry.begin() + static_cast<std::ptrdiff_t>(emit));
    ++stats.sync_cycles;
  }
  return stats;
}

GenerationStats write_candump(const Scenario& scenario, std::ostream& out) {
  can_io::CandumpWriter writer(out);
  can_io::CandumpRecord rec;
  rec.precision = can_io::TimestampPrecision::microseconds;
  GenerationStats stats = generate(scenario, [&](const CapturedFrame& f) {
    if (f.lost || (f.kind == FrameKind::sync && !scenario.bus.capture_sync)) return;
    rec.timestamp = std::chrono::nanoseconds(f.logged_ns);
    rec.interface.assign(f.interface);
    rec.frame = can_io::CanFrame{};
    const auto node = static_cast<std::uint32_t>(f.node);
    rec.frame.id = f.kind == FrameKind::sync    ? 0x080u
                   : f.kind == FrameKind::rpdo1 ? 0x200u + node
                   : f.kind == FrameKind::tpdo1 ? 0x180u + node
                                                : 0x280u + node;
    rec.frame.len = f.len;
    std::copy(f.data, f.data + f.len, rec.frame.data.begin());
    writer.write(rec);
  });
  stats.lines_written = writer.lines_written();
  return stats;
}

}  // namespace autoshaper::scenarios
