#pragma once
/// @file StoreTransferFunction.h
/// A transfer function bound to a store: its normalized and percentile domains
/// (TransferFunction.h's FunctionDomain) resolved against the store's value range, its value
/// histogram and the percentiles of its level-0 gradient magnitudes. Both renderers classify
/// with the bound function, so a relative preset means the same on either.

#include "classify/TransferFunction.h"
#include "store/Manifest.h"

namespace volcast {

/// What relative domains mean for the store of @p m.
DomainScales domainScales(const store::StoreManifest& m);

/// @p tf with absolute domains for the store of @p m (itself when already absolute).
TransferFunction bindToStore(const TransferFunction& tf, const store::StoreManifest& m);

}  // namespace volcast
