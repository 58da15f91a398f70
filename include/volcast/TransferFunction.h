#pragma once
/// @file volcast/TransferFunction.h
/// Transfer functions (data, gradient, thresholded, 2D weighted, 2D table, curvature), their
/// JSON form and domains, and binding them to a store's value range and percentiles.
#include "classify/TransferFunction.h"
#include "render/StoreTransferFunction.h"
