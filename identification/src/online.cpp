#include "autoshaper/identification/online.hpp"

#include <string>

namespace autoshaper::identification {

namespace {
const IdentificationOptions& checked(const IdentificationOptions& o, const TrackerOptions& t) {
  std::string error;
  if (!o.is_valid(&error) || !t.is_valid(&error)) throw shaping::InvalidArgument(error);
  return o;
}
}  // namespace

OnlineIdentifier::OnlineIdentifier(IdentificationOptions options, TrackerOptions tracker)
    : options_(checked(options, tracker)), segmenter_(options_.segmentation), tracker_(tracker) {}

std::vector<DecayEstimate> OnlineIdentifier::poll() {
  std::vector<DecayEstimate> out;
  for (RejectedWindow& r : segmenter_.take_rejected()) {
    DecayEstimate e;
    e.start_s = r.start_s;
    e.rejection = std::move(r);
    out.push_back(std::move(e));
  }
  FreeDecay d;
  while (segmenter_.pop_window(d)) {
    DecayEstimate e = estimate_decay(d, options_);
    if (e.confident()) tracker_.update(e.modes);
    out.push_back(std::move(e));
  }
  return out;
}

}  // namespace autoshaper::identification
