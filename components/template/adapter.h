/* The template's part of the native FMU state (components/native/native.h): its C core. */
#ifndef ADAPTER_H
#define ADAPTER_H

#include "model.h"

typedef struct {
    LagModel lag;
} ModelInternal;

#endif
