#pragma once
/// @file volcast/volcast.h
/// The whole public interface of libvolcast (link volcast::volcast after
/// find_package(volcast)): errors, the store, conversion, transfer functions and rendering.
#include "core/Error.h"
#include "core/Version.h"
#include "volcast/Convert.h"
#include "volcast/Render.h"
#include "volcast/Store.h"
#include "volcast/TransferFunction.h"
