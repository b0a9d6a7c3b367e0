"""Validation-layer messages, routed to the context that caused them.

The `vulkan` package stores one debug-messenger callback per process (vulkan-stack.md), so every
messenger shares `_debug_callback`; each passes its context's key as pUserData, and a message
lands only in that context's `validation_errors` / `validation_warnings`. A message without a
key (e.g. from the loader) goes to every live context.
"""
from __future__ import annotations

import itertools
import weakref

import vulkan as vk

from .binding import ffi, lib

_live_contexts: weakref.WeakSet = weakref.WeakSet()
_contexts_by_key: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
_keys = itertools.count(1)

# Known, harmless messages of the validation layers shipped with Debian 12 (1.3.239) when they
# meet a 1.4 driver; matched by message-id name.
_IGNORED_MESSAGE_IDS = ("Loader Message", "UNASSIGNED-BestPractices", "VUID-VkDeviceCreateInfo-pNext-pNext")

_SEVERITIES = lib.VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT | lib.VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT
_TYPES = lib.VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT | lib.VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT


def _debug_callback(severity, types, data, user_data):
    msg = ffi.string(data.pMessage).decode(errors="replace")
    msg_id = ffi.string(data.pMessageIdName).decode(errors="replace") if data.pMessageIdName else ""
    if any(msg_id.startswith(i) for i in _IGNORED_MESSAGE_IDS):
        return 0
    key = int(ffi.cast("uintptr_t", user_data)) if user_data else 0
    owner = _contexts_by_key.get(key)
    targets = [owner] if owner is not None else list(_live_contexts)
    if severity & lib.VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT:
        for ctx in targets:
            ctx.validation_errors.append(f"{msg_id}: {msg}")
        # VK_TRUE makes the validation layer skip the invalid call instead of passing it on: the
        # error is raised at the next check either way, but a hardware driver (NVIDIA's) may crash
        # the process on a call the spec leaves undefined, and then nothing is raised at all.
        return 1 if types & lib.VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT else 0
    elif severity & lib.VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT:
        for ctx in targets:
            ctx.validation_warnings.append(f"{msg_id}: {msg}")
    return 0


def watch(ctx):
    """Let `ctx` receive the messages no messenger key attributes to a context."""
    _live_contexts.add(ctx)


def unwatch(ctx):
    _live_contexts.discard(ctx)


def create_messenger(instance, ctx):
    """A debug messenger on `instance` whose errors and warnings go to `ctx`."""
    key = next(_keys)
    _contexts_by_key[key] = ctx
    create = vk.vkGetInstanceProcAddr(instance, "vkCreateDebugUtilsMessengerEXT")
    return create(instance, vk.VkDebugUtilsMessengerCreateInfoEXT(
        messageSeverity=_SEVERITIES, messageType=_TYPES, pfnUserCallback=_debug_callback,
        pUserData=ffi.cast("void *", key)), None)


def destroy_messenger(instance, messenger):
    destroy = vk.vkGetInstanceProcAddr(instance, "vkDestroyDebugUtilsMessengerEXT")
    destroy(instance, messenger, None)
