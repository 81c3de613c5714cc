#include "autoshaper/plugin/tuner.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <numeric>
#include <span>

#include "autoshaper/identification/segmentation.hpp"
#include "autoshaper/plugin/redesign.hpp"
#include "autoshaper/shaping/sensitivity.hpp"

namespace autoshaper::plugin {
namespace {
// A pause of the output this short (and of at most this many cycles) within a move is part
// of it: a target rounded to whole counts stands still for a cycle or a few where it creeps.
constexpr std::int64_t kMovePauseNs = 20'000'000;
constexpr std::size_t kMovePauseCycles = 4;
}  // namespace
namespace {

// Each mode of `modes` is a different one of `designed` within 3σ (both estimates' σ
// combined) in frequency and ζ, with its σ at most twice that one's, and none has a band of its
// own (amplitude- or position-dependent: its σ is the band's spread, not noise): the two sets
// differ by the estimates' noise alone.
bool same_modes(std::span<const identification::ModeEstimate> modes,
                std::span<const identification::ModeEstimate> designed) {
  auto linear = [](const identification::ModeEstimate& e) { return !(e.amplitude_dependent || e.position_dependent); };
  std::vector<bool> used(designed.size(), false);
  for (const identification::ModeEstimate& m : modes) {
    bool found = false;
    for (std::size_t k = 0; k < designed.size() && !found; ++k) {
      const identification::ModeEstimate& d = designed[k];
      if (used[k] || !linear(m) || !linear(d)) continue;
      found = std::abs(m.frequency_hz - d.frequency_hz) <= 3.0 * std::hypot(m.frequency_std_hz, d.frequency_std_hz) &&
              std::abs(m.damping_ratio - d.damping_ratio) <= 3.0 * std::hypot(m.damping_ratio_std, d.damping_ratio_std) &&
              m.frequency_std_hz <= 2.0 * d.frequency_std_hz && m.damping_ratio_std <= 2.0 * d.damping_ratio_std;
      if (found) used[k] = true;
    }
    if (!found) return false;
  }
  return true;
}

constexpr std::size_t kMovesKept = 64;
constexpr std::size_t kBeforeMoves = 3;
// Confident identifications the measured drift margin looks back over.
constexpr std::size_t kDriftHistory = 16;

nlohmann::json shaper_json(const shaping::Shaper& s) {
  nlohmann::json impulses = nlohmann::json::array();
  for (const auto& i : s.impulses())
    impulses.push_back({{"time_s", i.time_s}, {"amplitude", i.amplitude}});
  return impulses;
}

nlohmann::json estimate_json(const identification::ModeEstimate& e) {
  nlohmann::json j = {{"frequency_hz", e.frequency_hz},
                      {"frequency_std_hz", e.frequency_std_hz},
                      {"damping_ratio", e.damping_ratio},
                      {"damping_ratio_std", e.damping_ratio_std},
                      {"contribution", e.contribution}};
  if (e.amplitude_dependent) {
    j["amplitude_dependent"] = true;
    j["beta"] = e.chirp_rad;
    j["beta_std"] = e.chirp_std_rad;
    j["band_hz"] = {e.band_lo_hz, e.band_hi_hz};
    j["band_std_hz"] = {e.band_lo_std_hz, e.band_hi_std_hz};
    j["small_amplitude_frequency_hz"] = e.small_amplitude_frequency_hz;
  }
  return j;
}

}  // namespace

AxisTuner::AxisTuner(AxisConfig config, std::size_t axis_index, EventLog& events)
    : config_(std::move(config)),
      index_(axis_index),
      events_(events),
      mode_(config_.mode),
      tracker_([&] {
        identification::TrackerOptions o;
        o.max_modes = static_cast<std::size_t>(config_.identification.max_modes);
        return o;
      }()) {
  initial_.shaper = config_.initial_shaper.value_or(shaping::Shaper());
  initial_.design_modes = config_.initial_shaper_modes;  // one discretization for all shapers
  initial_.description = config_.initial_shaper ? "configured" : "none";
  initial_.origin = "initial";
}

AxisTuner::~AxisTuner() = default;

double AxisTuner::time_s(std::int64_t ns) const {
  // Any two int64 stamps: their difference can overflow int64 (UB), not double.
  std::int64_t d = 0;
  if (__builtin_sub_overflow(ns, t0_ns_, &d))
    return 1e-9 * (static_cast<double>(ns) - static_cast<double>(t0_ns_));
  return 1e-9 * static_cast<double>(d);
}

void AxisTuner::log(const std::string& event, nlohmann::json fields) {
  nlohmann::json e = {{"axis", index_}, {"name", config_.name}, {"event", event}};
  e["time_s"] = last_sample_s_;
  // The same instant on the host's clock (the cycle_time_ns it passed), so that a host can put
  // these lines on its own time base beside its own events.
  if (have_sample_) e["time_ns"] = last_sample_ns_;
  for (auto it = fields.begin(); it != fields.end(); ++it) e[it.key()] = it.value();
  events_.log(e);
}

std::unique_ptr<AxisRt> AxisTuner::make_rt(double cycle_period_s, std::size_t ring_capacity) {
  cycle_period_s_ = cycle_period_s;
  const double fs = 1.0 / cycle_period_s;
  id_options_ = identification::IdentificationOptions{};
  id_options_.max_modes = config_.identification.max_modes;
  id_options_.min_frequency_hz = config_.bounds.frequency_min_hz * 0.5;
  id_options_.max_frequency_hz = std::min(config_.bounds.frequency_max_hz * 1.5, 0.45 * fs);
  if (!(id_options_.max_frequency_hz > id_options_.min_frequency_hz))
    id_options_.max_frequency_hz = 0.0;
  id_options_.segmentation.min_window_s = config_.identification.min_window_s;
  id_options_.segmentation.min_samples =
      config_.identification.min_run_s > 0.0
          ? static_cast<std::size_t>(
                std::max(8.0, std::ceil(config_.identification.min_run_s / cycle_period_s - 1e-9)))
          : static_cast<std::size_t>(config_.identification.min_run_samples);
  id_options_.segmentation.max_window_s = config_.identification.window_s + 1.0;
  // The tuner's windows are its own, sized and reserved at activation (the reservation is
  // bounded there): the segmenter's sample cap must not refuse a long window at a fast cycle.
  id_options_.segmentation.max_window_samples = std::max(
      {id_options_.segmentation.max_window_samples, id_options_.segmentation.min_samples,
       static_cast<std::size_t>(std::ceil(id_options_.segmentation.max_window_s * fs)) + 1});
  id_options_.segmentation.target_rest_tolerance = config_.swap.rest_tolerance;
  std::string why;
  if (!id_options_.is_valid(&why)) throw shaping::InvalidArgument("identification: " + why);

  // The shaper in use so far (a re-activation keeps it), else the initial one.
  Record record = initial_;
  if (auto it = records_.find(seen_active_id_); it != records_.end()) record = it->second;
  records_.clear();
  record.id = next_id_++;
  shaping::DiscreteShaper discrete =
      record.design_modes.empty()
          ? discretize_configured(record.shaper, cycle_period_s)
          : shaping::DiscreteShaper(record.shaper, cycle_period_s,
                                    shaping::DiscretizationOptions{record.design_modes, -1});
  const auto history = static_cast<std::size_t>(
                           std::ceil(config_.bounds.duration_max_s / cycle_period_s)) + 4;
  if (discrete.length_samples() > history)
    throw shaping::InvalidArgument("initial shaper longer than bounds.duration_max_s");
  auto rt = std::make_unique<AxisRt>(
      history, ring_capacity, cycle_period_s, config_.swap,
      std::make_unique<PublishedShaper>(PublishedShaper{record.id, std::move(discrete)}));
  if (record.origin == "initial") initial_id_ = record.id;
  seen_active_id_ = published_id_ = last_good_id_ = record.id;
  records_[record.id] = record;
  verifying_id_ = 0;
  holdoff_moves_ = 0;
  rt_ = rt.get();

  have_sample_ = in_move_ = window_open_ = seen_move_ = false;
  window_.time_s.clear();
  window_.value.clear();
  const auto window_samples =
      static_cast<std::size_t>(config_.identification.window_s / cycle_period_s) + 64;
  window_.time_s.reserve(window_samples);
  window_.value.reserve(window_samples);
  log("activated", {{"cycle_period_s", cycle_period_s}, {"shaper_id", record.id},
                    {"history_samples", rt->history_samples()}});
  return rt;
}

void AxisTuner::detach() {
  if (rt_) poll();
  rt_ = nullptr;
}

void AxisTuner::poll() {
  if (!rt_) return;
  rt_->reclaim();
  Sample s;
  while (rt_->pop_sample(s)) on_sample(s);
}

void AxisTuner::on_sample(const Sample& s) {
  if (!have_sample_) {
    have_sample_ = true;
    t0_ns_ = s.time_ns;
    last_shaped_ = rest_position_ = previous_rest_ = s.shaped;
  }
  last_sample_s_ = time_s(s.time_ns);
  last_sample_ns_ = s.time_ns;
  if (s.flags & Sample::kMeasurementOnly) {
    // One of several measurements that arrived in one cycle: it joins the open window (with
    // its own sampling time) and is no cycle of the move segmentation.
    if (window_open_) add_measurement(s);
    return;
  }
  if (s.shaper_id != seen_active_id_) {
    seen_active_id_ = s.shaper_id;
    ++swaps_adopted_;
    const auto it = records_.find(s.shaper_id);
    log("adopted", {{"time_s", time_s(s.time_ns)},
                    {"shaper_id", s.shaper_id},
                    {"shaper", it != records_.end() ? it->second.description : "?"},
                    {"crossfade", (s.flags & Sample::kCrossfade) != 0}});
    prune_records();
  }
  // A move starts when the shaped target leaves the rest position by more than the axis's
  // resolution (a shaper swapped at rest moves the output by rounding, ~1e-12 counts: no
  // move); once moving, it ends at the first cycle the output stops changing (within
  // rest_tolerance) at the target. A step through a shaper is a staircase whose flat
  // stretches between the impulses are still part of the move: the output is not at the
  // target yet.
  const double step = std::abs(s.shaped - last_shaped_);
  const bool at_target =
      !std::isfinite(s.target) ||
      std::abs(s.shaped - s.target) <= std::max(config_.target_resolution, config_.swap.rest_tolerance);
  const bool changed =
      in_move_ ? step > config_.swap.rest_tolerance
               : step > config_.swap.rest_tolerance &&
                     std::abs(s.shaped - rest_position_) >
                         std::max(config_.target_resolution, config_.swap.rest_tolerance);
  last_shaped_ = s.shaped;
  if (changed) {
    // (The stamps come from the host and may jump anywhere: compared without overflow.)
    const bool soon_after_end =
        s.time_ns >= move_end_ns_ &&
        static_cast<std::uint64_t>(s.time_ns) - static_cast<std::uint64_t>(move_end_ns_) <=
            static_cast<std::uint64_t>(kMovePauseNs);
    if (window_open_ && soon_after_end && window_cycles_ <= kMovePauseCycles) {
      // The output stood still for a cycle or two and moves on: a target rounded to counts
      // in a slow start or end (a step of one count every few cycles), not a move's end.
      // The window opened for it is dropped and the move goes on.
      window_open_ = false;
      --move_count_;
      rest_position_ = previous_rest_;
      previous_rest_ = undo_previous_rest_;
      seen_move_ = undo_seen_move_;
      in_move_ = true;
    }
    if (window_open_) close_window();  // the next move started
    if (!in_move_) {
      in_move_ = true;
      move_shaper_id_ = s.shaper_id;
      move_mixed_ = (s.flags & Sample::kCrossfade) != 0;
    } else if (s.shaper_id != move_shaper_id_ || (s.flags & Sample::kCrossfade)) {
      move_mixed_ = true;
    }
  } else if (in_move_ && at_target) {
    in_move_ = false;
    undo_seen_move_ = seen_move_;
    undo_previous_rest_ = previous_rest_;
    move_end_ns_ = s.time_ns;
    seen_move_ = true;
    ++move_count_;
    previous_rest_ = rest_position_;
    rest_position_ = s.shaped;
    window_.time_s.clear();
    window_.value.clear();
    window_.start_s = time_s(s.time_ns);
    window_.end_s = window_.start_s;
    window_.rest_position = rest_position_;
    window_peak_ = 0.0;
    window_cycles_ = window_non_finite_ = window_time_dropped_ = 0;
    window_open_ = true;
  }
  if (!window_open_) return;
  ++window_cycles_;
  add_measurement(s);
  window_.end_s = time_s(s.time_ns);
  if (window_.end_s - window_.start_s >= config_.identification.window_s) close_window();
}

void AxisTuner::add_measurement(const Sample& s) {
  // A NaN or inf measurement was ignored by the RT half: the window has a gap there.
  if (s.flags & Sample::kNonFinite) ++window_non_finite_;
  if ((s.flags & Sample::kMeasured) && (s.flags & Sample::kFresh) &&
      window_.time_s.size() < window_.time_s.capacity()) {
    const double t = time_s(s.measured_time_ns);
    const double v = config_.signal == SignalKind::position ? s.measured - rest_position_
                                                            : -s.measured;
    if (!window_.time_s.empty() && t <= window_.time_s.back()) {
      // Backwards or a repeated timestamp: the sample cannot be placed; drop it (a gap).
      ++window_time_dropped_;
    } else if (t >= window_.start_s) {
      window_.time_s.push_back(t);
      window_.value.push_back(v);
      window_peak_ = std::max(window_peak_, std::abs(v));
    }
  }
}

void AxisTuner::close_window() {
  window_open_ = false;
  MoveRecord m;
  m.index = move_count_;
  m.shaper_id = move_shaper_id_;
  m.mixed = move_mixed_;
  m.end_s = window_.start_s;
  m.distance = std::abs(rest_position_ - previous_rest_);
  m.residual = window_peak_;
  m.residual_ratio = m.distance > 0.0 ? m.residual / m.distance : 0.0;
  m.noise_std = identification::difference_noise_std(window_.value);
  const bool usable = window_.duration_s() >= config_.identification.min_window_s &&
                      window_.size() >= id_options_.segmentation.min_samples && m.distance > 0.0;
  if (moves_.size() >= kMovesKept) moves_.erase(moves_.begin());
  moves_.push_back(m);
  last_move_ = m;
  const auto it = records_.find(m.shaper_id);
  log("move", {{"time_s", m.end_s},
               {"move", m.index},
               {"shaper_id", m.shaper_id},
               {"shaper", it != records_.end() ? it->second.description : "?"},
               {"mixed", m.mixed},
               {"distance", m.distance},
               {"residual_vibration", m.residual},
               {"residual_vibration_ratio", m.residual_ratio},
               {"non_finite_measurements", window_non_finite_},
               {"out_of_order_measurements", window_time_dropped_},
               {"analysed", usable}});
  if (!usable) return;
  if (const auto fault = window_fault()) {
    reject_window(moves_.back(), fault->first, fault->second);
    return;
  }
  // Identify first: verification needs to know whether the plant itself moved.
  const bool identified = analyse(moves_.back());
  // A window refused for bad data says nothing about the shaper either.
  if (window_bad_) return;
  verify(m);
  if (!identified || mode_ == TuningMode::fixed) return;
  if (holdoff_moves_ > 0) {
    --holdoff_moves_;
    return;
  }
  redesign(force_next_);
}

void AxisTuner::verify(const MoveRecord& m) {
  if (verifying_id_ == 0 || m.shaper_id != verifying_id_ || m.mixed) return;
  verify_after_.push_back(m.residual_ratio);
  verify_after_abs_.push_back(m.residual);
  verify_noise_ = std::max(verify_noise_, m.noise_std);
  if (verify_after_.size() < static_cast<std::size_t>(config_.verification.moves)) return;
  const auto mean = [](const std::vector<double>& v) {
    return std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
  };
  const double after = mean(verify_after_);
  const double after_abs = mean(verify_after_abs_);
  const std::uint32_t tested = verifying_id_;
  verifying_id_ = 0;
  // Worse: by the margin, above the noise, and by enough to matter: a shaper that leaves a
  // fifth of the tolerance or less (1 % by default) stands, even if the one before left less
  // (0.2 % against 0.5 %: rounding and noise, and rolling back for it churns the axis).
  const bool worse = verify_before_ > 0.0 &&
                     after > verify_before_ * (1.0 + config_.verification.margin) &&
                     after_abs > 4.0 * verify_noise_ && after > 0.2 * config_.tolerance;
  // Worse because the plant changed (the last good shaper would not fit it either) is not the
  // new shaper's fault: keep it and let the next redesign follow the plant.
  const std::vector<identification::ModeEstimate> now = shaped_modes();
  if (worse && !now.empty() && records_.count(last_good_id_)) {
    double v_good = 0.0;
    for (const auto& e : now)
      v_good = std::max(v_good, shaping::residual_vibration(records_.at(last_good_id_).shaper,
                                                            e.mode()));
    if (v_good > config_.tolerance) {
      log("verification_inconclusive",
          {{"shaper_id", tested},
           {"residual_vibration_ratio_before", verify_before_},
           {"residual_vibration_ratio_after", after},
           {"reason", fmt::format("the plant moved: the last good shaper would leave {:.1f} % at "
                                  "the current estimate", 100.0 * v_good)}});
      last_good_id_ = tested;
      prune_records();
      return;
    }
  }
  if (!worse) {
    last_good_id_ = tested;
    log("verified", {{"shaper_id", tested},
                     {"residual_vibration_ratio_before", verify_before_},
                     {"residual_vibration_ratio_after", after}});
    prune_records();
    return;
  }
  Record good = records_.at(last_good_id_);
  good.origin = "rollback";
  const std::uint32_t id = publish_record(good);
  if (id == 0) return;
  last_good_id_ = id;
  ++rollbacks_;
  holdoff_moves_ = 2;
  tracker_.reset();
  frequency_history_.clear();
  // A shorter design that covered the band on paper did worse on the plant: until the plant
  // is seen to change, a shaper that still covers the band is not swapped for a shorter one
  // (else the same short design comes back and the axis ping-pongs between the two).
  shorter_swap_blocked_ = true;
  log("rollback", {{"from_shaper_id", tested},
                   {"to_shaper_id", id},
                   {"shaper", good.description},
                   {"reason", fmt::format("residual vibration ratio {:.4g} after the swap > {:.4g} "
                                          "before × (1 + margin {:.3g})",
                                          after, verify_before_, config_.verification.margin)}});
}

std::vector<identification::ModeEstimate> AxisTuner::shaped_modes() const {
  std::vector<identification::ModeEstimate> out;
  for (const auto& t : tracker_.modes())
    if (t.estimate.contribution >= config_.identification.min_contribution)
      out.push_back(t.estimate);
  return out;
}

std::optional<std::pair<std::string, std::string>> AxisTuner::window_fault() const {
  // Up to 1 % of the cycles may be bridged as gaps (a sample lost now and then is normal);
  // more means the sensor or its link is failing and the window is not trusted.
  const double allowed = 0.01 * static_cast<double>(std::max<std::size_t>(window_cycles_, 1));
  if (static_cast<double>(window_non_finite_) > allowed)
    return std::make_pair(
        std::string("non_finite"),
        fmt::format("{} of {} measurements in the window were NaN or infinite (at most 1 % are "
                    "bridged as gaps)", window_non_finite_, window_cycles_));
  if (static_cast<double>(window_time_dropped_) > allowed)
    return std::make_pair(
        std::string("time_order"),
        fmt::format("{} of {} measurements had a timestamp not after the previous one "
                    "(backwards or repeated; at most 1 % are dropped as gaps)",
                    window_time_dropped_, window_cycles_));
  return std::nullopt;
}

void AxisTuner::reject_window(MoveRecord& move, const std::string& reason,
                              const std::string& detail) {
  move.rejected = true;
  if (last_move_ && last_move_->index == move.index) last_move_->rejected = true;
  window_bad_ = true;
  // A rejected window is a move judged and not identified: identified + unidentified stays
  // the count of moves analysed (hosts wait on it); windows_rejected says how many of them.
  ++unidentified_moves_;
  ++windows_rejected_;
  ++window_rejection_reasons_[reason];
  last_identification_note_ = fmt::format("window rejected: {}: {}", reason, detail);
  log("window_rejected", {{"move", move.index},
                          {"reason", reason},
                          {"detail", detail},
                          {"kept_shaper_id", seen_active_id_}});
}

bool AxisTuner::analyse(MoveRecord& m) {
  window_bad_ = false;
  if (mode_ == TuningMode::fixed) return false;
  std::vector<identification::ModeEstimate> modes;
  std::string note;
  if (injected_) {
    modes = std::move(*injected_);
    injected_.reset();
    note = "injected";
  } else {
    try {
      const identification::DecayEstimate e = identification::estimate_decay(window_, id_options_);
      modes = e.modes;
      if (!e.confident() && e.rejection) {
        using identification::RejectionReason;
        const RejectionReason r = e.rejection->reason;
        if (r == RejectionReason::outlier || r == RejectionReason::frozen ||
            r == RejectionReason::clipped) {
          // Bad data, not a plant without a mode: leave the tracked estimate alone.
          reject_window(m, r == RejectionReason::clipped ? "saturated" : std::string(to_string(r)),
                        e.rejection->detail);
          return false;
        }
        note = fmt::format("{}: {}", identification::to_string(e.rejection->reason),
                           e.rejection->detail);
      }
    } catch (const std::exception& ex) {
      note = fmt::format("identification failed: {}", ex.what());
    }
  }
  last_identification_note_ = note;
  if (modes.empty()) {
    ++unidentified_moves_;
    tracker_.update({});
    log("identification", {{"move", m.index}, {"confident", false}, {"reason", note}});
    return false;
  }
  ++identified_moves_;
  tracker_.update(modes);
  last_estimate_.clear();
  for (const auto& t : tracker_.modes()) last_estimate_.push_back(t.estimate);
  // The drift history: the dominant measured mode of each confident window. A detected change
  // (a payload step) starts it afresh: a step is not drift.
  if (tracker_.changed()) {
    frequency_history_.clear();
    shorter_swap_blocked_ = false;
  }
  const auto dominant = std::max_element(
      modes.begin(), modes.end(),
      [](const auto& a, const auto& b) { return a.contribution < b.contribution; });
  if (dominant != modes.end() && std::isfinite(dominant->frequency_hz)) {
    // Another mode dominates now (the one that did is shaped away, or a weaker one shows):
    // the spread between two modes is not drift. The history follows one mode at a time.
    if (!frequency_history_.empty() &&
        std::abs(std::log(dominant->frequency_hz / frequency_history_.back().frequency_hz)) >
            identification::TrackerOptions{}.max_association_log_distance)
      frequency_history_.clear();
    frequency_history_.push_back({dominant->frequency_hz, dominant->frequency_std_hz});
    if (frequency_history_.size() > kDriftHistory) frequency_history_.pop_front();
  }
  nlohmann::json measured = nlohmann::json::array(), tracked = nlohmann::json::array();
  for (const auto& e : modes) measured.push_back(estimate_json(e));
  for (const auto& e : last_estimate_) tracked.push_back(estimate_json(e));
  log("identification", {{"move", m.index},
                         {"confident", true},
                         {"measured", measured},
                         {"tracked", tracked},
                         {"change_detected", tracker_.changed()}});
  return true;
}

double AxisTuner::measured_drift() const {
  if (frequency_history_.size() < 2) return 0.0;
  const TrackedFrequency& now = frequency_history_.back();
  double drift = 0.0;
  for (const TrackedFrequency& h : frequency_history_) {
    // What the two estimates' own 3σ do not explain.
    const double unexplained = std::abs(h.frequency_hz - now.frequency_hz) -
                               3.0 * std::hypot(h.std_hz, now.std_hz);
    drift = std::max(drift, unexplained / now.frequency_hz);
  }
  return drift;
}

double AxisTuner::drift_margin() const {
  if (!config_.redesign.measured_drift) return config_.drift_margin;
  return std::min(0.5, std::max(config_.drift_margin, measured_drift()));
}

void AxisTuner::redesign(bool force) {
  std::vector<identification::ModeEstimate> modes = shaped_modes();
  if (modes.empty() || !rt_) return;
  if (verifying_id_ != 0 || published_id_ != seen_active_id_ || rt_->swap_pending()) return;
  const Record& current = records_.at(seen_active_id_);
  // A mode the shaper in use was designed for and that no estimate is near any more: shaped
  // away, not gone. It stays in the design (the tracker forgets a mode it has not seen for a
  // few moves, and dropping its shaping would bring its vibration back).
  std::vector<double> kept_hz;
  for (const identification::ModeEstimate& e : current.design_estimates) {
    const bool seen = std::any_of(modes.begin(), modes.end(), [&](const auto& m) {
      return std::abs(m.frequency_hz / e.frequency_hz - 1.0) <= config_.bounds.max_change_ratio;
    });
    if (!seen) {
      modes.push_back(e);
      kept_hz.push_back(e.frequency_hz);
    }
  }
  const double drift = drift_margin();
  DesignOutcome outcome = design_shaper(modes, config_, cycle_period_s_, current.design_modes,
                                        RedesignContext{&design_cache_, drift});
  if (outcome.design) last_design_time_s_ = outcome.design->design_time_s;
  const bool hold = mode_ == TuningMode::recommend || frozen_;
  if (hold) {
    nlohmann::json r = {{"based_on_move", move_count_}};
    if (outcome.design) {
      r["shaper"] = outcome.design->description;
      r["duration_s"] = outcome.design->shaper.duration_s();
      r["worst_vibration"] = outcome.design->worst_vibration;
      r["impulses"] = shaper_json(outcome.design->shaper);
    } else {
      r["rejected"] = outcome.reason;
      r["detail"] = outcome.detail;
    }
    recommendation_ = r;
    log("recommendation", r);
    return;
  }
  // The shaper in use is kept while it covers the new band, or while it was designed for the
  // same modes (same_modes; not right after a detected change) with at least this drift
  // margin: then the bands differ by the
  // estimates' noise, the one it covers holds the truth as surely as a new one would, and
  // redesigning would churn the axis through a swap and a verification per identification.
  // (Designs used to aim 0.25 % beyond the band for that, 2 % of the shaper's length.)
  const double v_current = worst_vibration(current.shaper, modes, drift);
  const bool designed_for_these = current.origin == "redesign" && !tracker_.changed() &&
                                  drift <= current.drift_margin && same_modes(modes, current.design_estimates);
  if (!force && (v_current <= config_.tolerance || designed_for_these)) {
    // The shaper in use still covers the band; change only for a clearly shorter one.
    if (!outcome.design || shorter_swap_blocked_ ||
        !(outcome.design->shaper.duration_s() < 0.9 * current.shaper.duration_s()))
      return;
  }
  if (!outcome.design) {
    ++rejections_;
    ++rejection_reasons_[outcome.reason];
    last_rejection_ = fmt::format("{}: {}", outcome.reason, outcome.detail);
    log("rejected", {{"reason", outcome.reason},
                     {"detail", outcome.detail},
                     {"kept_shaper_id", seen_active_id_}});
    return;
  }
  force_next_ = false;
  Record r;
  r.shaper = outcome.design->shaper;
  r.design_modes = outcome.design->design_modes;
  r.design_estimates = modes;
  r.drift_margin = drift;
  r.description = outcome.design->description;
  r.family = outcome.design->family;
  r.origin = "redesign";
  publish(std::move(r), outcome.design->worst_vibration, kept_hz);
}

std::uint32_t AxisTuner::publish_record(Record record) {
  if (!rt_) return 0;
  record.id = next_id_++;
  try {
    shaping::DiscreteShaper discrete =
        record.design_modes.empty()
            ? discretize_configured(record.shaper, cycle_period_s_)
            : shaping::DiscreteShaper(record.shaper, cycle_period_s_,
                                      shaping::DiscretizationOptions{record.design_modes, -1});
    auto p = std::make_unique<PublishedShaper>(PublishedShaper{record.id, std::move(discrete)});
    if (!rt_->publish(std::move(p))) {
      log("error", {{"detail", "shaper does not fit the history"}});
      return 0;
    }
  } catch (const std::exception& e) {
    log("error", {{"detail", fmt::format("cannot place shaper on the cycle: {}", e.what())}});
    return 0;
  }
  // A pending (never adopted) shaper is replaced and its record dropped.
  if (published_id_ != seen_active_id_ && published_id_ != last_good_id_)
    records_.erase(published_id_);
  published_id_ = record.id;
  records_[record.id] = std::move(record);
  return published_id_;
}

bool AxisTuner::publish(Record record, double worst_v, const std::vector<double>& kept_hz) {
  // Residual before: the last moves with the shaper in use.
  double sum = 0.0;
  std::size_t n = 0;
  for (auto it = moves_.rbegin(); it != moves_.rend() && n < kBeforeMoves; ++it) {
    if (it->shaper_id != seen_active_id_ || it->mixed || it->rejected || it->distance <= 0.0)
      continue;
    sum += it->residual_ratio;
    ++n;
  }
  const std::string description = record.description;
  const nlohmann::json impulses = shaper_json(record.shaper);
  const double duration = record.shaper.duration_s();
  const std::uint32_t id = publish_record(std::move(record));
  if (id == 0) return false;
  ++swaps_published_;
  verify_before_ = n ? sum / static_cast<double>(n) : 0.0;
  verify_after_.clear();
  verify_after_abs_.clear();
  verify_noise_ = 0.0;
  if (config_.verification.moves > 0) verifying_id_ = id;
  else last_good_id_ = id;
  nlohmann::json event = {{"shaper_id", id},
                           {"shaper", description},
                           {"duration_s", duration},
                           {"worst_vibration", worst_v},
                           {"impulses", impulses},
                           {"residual_vibration_ratio_before", verify_before_}};
  if (!kept_hz.empty()) event["kept_modes_hz"] = kept_hz;
  log("publish", std::move(event));
  return true;
}

void AxisTuner::prune_records() {
  for (auto it = records_.begin(); it != records_.end();) {
    const std::uint32_t id = it->first;
    if (id == seen_active_id_ || id == published_id_ || id == last_good_id_ ||
        id == verifying_id_)
      ++it;
    else
      it = records_.erase(it);
  }
}

void AxisTuner::inject_estimates(std::vector<identification::ModeEstimate> modes) {
  injected_ = std::move(modes);
}

std::uint32_t AxisTuner::active_shaper_id() const { return seen_active_id_; }

const shaping::Shaper& AxisTuner::active_shaper() const {
  const auto it = records_.find(seen_active_id_);
  return it != records_.end() ? it->second.shaper : initial_.shaper;
}

bool AxisTuner::command(TunerCommand command, std::string_view argument, std::string* error) {
  auto refuse = [&](std::string why) {
    if (error) *error = std::move(why);
    return false;
  };
  switch (command) {
    case TunerCommand::reidentify:
      tracker_.reset();
      frequency_history_.clear();
      shorter_swap_blocked_ = false;
      last_estimate_.clear();
      force_next_ = true;
      holdoff_moves_ = 0;
      log("command", {{"command", "reidentify"}});
      return true;
    case TunerCommand::freeze:
      if (argument.empty() || argument == "on") frozen_ = true;
      else if (argument == "off") frozen_ = false;
      else return refuse(fmt::format("freeze: argument must be \"on\" or \"off\", got \"{}\"", argument));
      log("command", {{"command", "freeze"}, {"frozen", frozen_}});
      return true;
    case TunerCommand::set_mode: {
      const auto m = tuning_mode_from_string(argument);
      if (!m) return refuse(fmt::format("set_mode: argument must be auto, recommend or fixed, got \"{}\"", argument));
      mode_ = *m;
      log("command", {{"command", "set_mode"}, {"mode", to_string(mode_)}});
      return true;
    }
    case TunerCommand::roll_back: {
      if (!rt_) return refuse("roll_back: the axis is not active");
      if (last_good_id_ == seen_active_id_ && published_id_ == seen_active_id_)
        return refuse("roll_back: the shaper in use is the last good one");
      Record good = records_.at(last_good_id_);
      good.origin = "rollback";
      const std::uint32_t from = published_id_;
      const std::uint32_t id = publish_record(good);
      if (id == 0) return refuse("roll_back: could not publish");
      last_good_id_ = id;
      verifying_id_ = 0;
      ++rollbacks_;
      log("rollback", {{"from_shaper_id", from}, {"to_shaper_id", id},
                       {"shaper", good.description}, {"reason", "command"}});
      return true;
    }
    case TunerCommand::reset: {
      if (!rt_) return refuse("reset: the axis is not active");
      Record init = initial_;
      init.origin = "reset";
      const std::uint32_t id = publish_record(init);
      if (id == 0) return refuse("reset: could not publish");
      last_good_id_ = id;
      verifying_id_ = 0;
      tracker_.reset();
      frequency_history_.clear();
      last_estimate_.clear();
      recommendation_.reset();
      log("command", {{"command", "reset"}, {"shaper_id", id}});
      return true;
    }
  }
  return refuse("unknown command");
}

nlohmann::json AxisTuner::status() const {
  nlohmann::json j;
  j["name"] = config_.name;
  j["node_id"] = config_.node_id;
  j["mode"] = to_string(mode_);
  j["frozen"] = frozen_;
  const auto it = records_.find(seen_active_id_);
  const Record& r = it != records_.end() ? it->second : initial_;
  j["shaper"] = {{"id", seen_active_id_},
                 {"description", r.description},
                 {"family", r.family},
                 {"origin", r.origin},
                 {"duration_s", r.shaper.duration_s()},
                 {"impulses", shaper_json(r.shaper)}};
  j["pending_shaper_id"] = published_id_ != seen_active_id_ ? nlohmann::json(published_id_)
                                                             : nlohmann::json(nullptr);
  j["last_good_shaper_id"] = last_good_id_;
  j["verifying_shaper_id"] = verifying_id_ ? nlohmann::json(verifying_id_) : nlohmann::json(nullptr);
  nlohmann::json est = nlohmann::json::array();
  for (const auto& e : last_estimate_) est.push_back(estimate_json(e));
  j["estimate"] = est;
  j["moves"] = move_count_;
  j["drift_margin"] = {{"configured", config_.drift_margin},
                       {"measured", measured_drift()},
                       {"in_force", drift_margin()},
                       {"mode", config_.redesign.measured_drift ? "floor" : "fixed"}};
  j["redesign"] = {{"last_design_time_s", last_design_time_s_},
                   {"cache_size", design_cache_.size()},
                   {"cache_hits", design_cache_.hits()},
                   {"cache_misses", design_cache_.misses()}};
  if (last_move_) {
    j["last_move"] = {{"move", last_move_->index},
                      {"shaper_id", last_move_->shaper_id},
                      {"distance", last_move_->distance},
                      {"residual_vibration", last_move_->residual},
                      {"residual_vibration_units", last_move_->residual / config_.counts_per_unit},
                      {"residual_vibration_ratio", last_move_->residual_ratio}};
  } else {
    j["last_move"] = nullptr;
  }
  j["identified_moves"] = identified_moves_;
  j["unidentified_moves"] = unidentified_moves_;
  j["last_identification_note"] = last_identification_note_;
  j["swaps"] = swaps_adopted_;
  j["swaps_published"] = swaps_published_;
  j["rollbacks"] = rollbacks_;
  j["rejections"] = rejections_;
  j["rejection_reasons"] = rejection_reasons_;
  j["last_rejection"] = last_rejection_;
  j["windows_rejected"] = windows_rejected_;
  j["window_rejection_reasons"] = window_rejection_reasons_;
  j["recommendation"] = recommendation_ ? *recommendation_ : nlohmann::json(nullptr);
  return j;
}

}  // namespace autoshaper::plugin
