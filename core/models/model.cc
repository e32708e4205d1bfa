#include "core/models/model.h"

namespace natmo {

std::string_view ModelFamilyName(ModelFamily f) {
  switch (f) {
    case ModelFamily::kNaiveBayes: return "nb";
    case ModelFamily::kMixture: return "mog";
    case ModelFamily::kHmm: return "hmm";
    case ModelFamily::kSlds: return "slds";
  }
  return "?";
}

}  // namespace natmo
