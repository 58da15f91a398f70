#include "classify/Gradient.h"

#include "core/Error.h"

namespace volcast {

const char* toString(GradientEstimator e) {
    switch (e) {
    case GradientEstimator::Cd6: return "cd6";
    case GradientEstimator::Cd27: return "cd27";
    }
    return "?";
}

GradientEstimator parseGradientEstimator(const std::string& name, const std::string& what) {
    if (name == "cd6") return GradientEstimator::Cd6;
    if (name == "cd27") return GradientEstimator::Cd27;
    fail(ErrorCategory::Usage, what, ": unknown gradient estimator '", name,
         "' (expected cd6 or cd27)");
}

}  // namespace volcast
