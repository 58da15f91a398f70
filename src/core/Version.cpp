#include "core/Version.h"

namespace volcast {

const char* version() {
    return VOLCAST_VERSION;
}

}  // namespace volcast
