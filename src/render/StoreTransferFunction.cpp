#include "render/StoreTransferFunction.h"

namespace volcast {

DomainScales domainScales(const store::StoreManifest& m) {
    DomainScales s;
    s.valueRange = m.valueRange;
    s.valuePercentiles = store::percentiles(m.histogram);
    s.gradientPercentiles = m.levels.front().gradientMagnitudePercentiles;
    return s;
}

TransferFunction bindToStore(const TransferFunction& tf, const store::StoreManifest& m) {
    return tf.absolute() ? tf : resolveDomains(tf, domainScales(m));
}

}  // namespace volcast
