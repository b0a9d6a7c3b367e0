"""Descriptor sets and compute/graphics pipelines (dynamic rendering, vertex pulling: no vertex
input state; shaders read their vertices from storage buffers)."""
from __future__ import annotations

import vulkan as vk

from .binding import call, ffi, lib
from .context import Context
from .errors import UnsupportedError
from .reflect import declared_set, resolve
from .resources import FORMATS, Buffer, Image, Resource

DESCRIPTOR_TYPES = {
    "storage_buffer": lib.VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
    "uniform_buffer": lib.VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER,
    "storage_image": lib.VK_DESCRIPTOR_TYPE_STORAGE_IMAGE,
    "sampled_image": lib.VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
    "accel": lib.VK_DESCRIPTOR_TYPE_ACCELERATION_STRUCTURE_KHR,
}


class SetLayout(Resource):
    """A descriptor-set layout from [(binding, kind)], visible to every stage. `declared` makes
    one from what the shaders declare, so that its groups are filled by name."""
    names = None  # GLSL name -> reflect.Declared, where the layout comes from the shaders

    @classmethod
    def declared(cls, ctx: Context, owner: str, shaders: dict[str, bytes], index: int) -> "SetLayout":
        """Set `index` as the SPIR-V `shaders` (label -> module) declare it: the binding numbers
        and descriptor kinds are the shaders' own, so the host never writes them. Its BindGroups
        take their resources by GLSL name; `owner` (who binds them) names every error."""
        names = declared_set(owner, shaders, index)
        layout = cls(ctx, [(d.binding, d.kind) for d in names.values()])
        layout.names, layout.owner, layout.index, layout.shaders = names, owner, index, tuple(shaders)
        return layout

    def __init__(self, ctx: Context, bindings: list[tuple[int, str]]):
        self.ctx, self.bindings = ctx, dict(bindings)
        infos = [vk.VkDescriptorSetLayoutBinding(binding=b, descriptorType=DESCRIPTOR_TYPES[k], descriptorCount=1,
                                                 stageFlags=lib.VK_SHADER_STAGE_ALL)
                 for b, k in sorted(self.bindings.items())]
        self.handle = call("vkCreateDescriptorSetLayout", vk.vkCreateDescriptorSetLayout, ctx.device,
                           vk.VkDescriptorSetLayoutCreateInfo(bindingCount=len(infos), pBindings=infos or None), None)
        ctx._track(self)

    def _destroy(self):
        vk.vkDestroyDescriptorSetLayout(self.ctx.device, self.handle, None)


class BindGroup(Resource):
    """One descriptor set (with its own small pool) holding the given resources: binding ->
    resource, or GLSL name -> resource where the layout is `SetLayout.declared`."""

    def __init__(self, layout: SetLayout, resources: dict):
        ctx = self.ctx = layout.ctx
        if layout.names is not None:
            resources = resolve(layout.owner, layout.names, layout.index, resources, layout.shaders)
        missing = set(layout.bindings) - set(resources)
        if missing:
            raise ValueError(f"bind group lacks bindings {sorted(missing)}")
        counts: dict[int, int] = {}
        for kind in layout.bindings.values():
            counts[DESCRIPTOR_TYPES[kind]] = counts.get(DESCRIPTOR_TYPES[kind], 0) + 1
        # An empty set still needs a pool with one size entry (poolSizeCount must be > 0).
        sizes = [vk.VkDescriptorPoolSize(type=t, descriptorCount=n) for t, n in counts.items()] or \
            [vk.VkDescriptorPoolSize(type=lib.VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, descriptorCount=1)]
        self.pool = call("vkCreateDescriptorPool", vk.vkCreateDescriptorPool, ctx.device, vk.VkDescriptorPoolCreateInfo(
            maxSets=1, poolSizeCount=len(sizes), pPoolSizes=sizes or None), None)
        self.handle = call("vkAllocateDescriptorSets", vk.vkAllocateDescriptorSets, ctx.device,
                           vk.VkDescriptorSetAllocateInfo(descriptorPool=self.pool, descriptorSetCount=1,
                                                          pSetLayouts=[layout.handle]))[0]
        self.resources = dict(resources)  # keeps them alive as long as the set
        writes, keep = [], []
        for b, kind in sorted(layout.bindings.items()):
            res = resources[b]
            w = dict(dstSet=self.handle, dstBinding=b, dstArrayElement=0, descriptorCount=1,
                     descriptorType=DESCRIPTOR_TYPES[kind])
            if kind in ("storage_buffer", "uniform_buffer"):
                assert isinstance(res, Buffer), f"binding {b} wants a buffer"
                w["pBufferInfo"] = [vk.VkDescriptorBufferInfo(buffer=res.handle, offset=0, range=res.alloc_size)]
            elif kind == "storage_image":
                assert isinstance(res, Image), f"binding {b} wants an image"
                w["pImageInfo"] = [vk.VkDescriptorImageInfo(imageView=res.view, imageLayout=lib.VK_IMAGE_LAYOUT_GENERAL)]
            elif kind == "sampled_image":
                img, smp = res
                w["pImageInfo"] = [vk.VkDescriptorImageInfo(sampler=smp.handle, imageView=img.view,
                                                            imageLayout=lib.VK_IMAGE_LAYOUT_GENERAL)]
            elif kind == "accel":
                handles = ffi.new("VkAccelerationStructureKHR[1]", [res.handle])
                ext = vk.VkWriteDescriptorSetAccelerationStructureKHR(
                    sType=lib.VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET_ACCELERATION_STRUCTURE_KHR,
                    accelerationStructureCount=1, pAccelerationStructures=handles)
                keep += [handles, ext]
                w["pNext"] = ffi.addressof(ext)
            writes.append(vk.VkWriteDescriptorSet(**w))
        if writes:
            vk.vkUpdateDescriptorSets(ctx.device, len(writes), writes, 0, None)
        ctx._track(self)

    def _destroy(self):
        vk.vkDestroyDescriptorPool(self.ctx.device, self.pool, None)


def declared_group(ctx: Context, owner: str, shaders: dict[str, bytes], index: int,
                   resources: dict[str, object]) -> tuple[SetLayout, BindGroup]:
    """(layout, group) of descriptor set `index` as the SPIR-V `shaders` (label -> module) declare
    it, holding `resources` by GLSL name; the caller owns both. A name they do not declare, or a
    binding they declare and `resources` leaves out, is a reflect.BindingError naming `owner`."""
    layout = SetLayout.declared(ctx, owner, shaders, index)
    try:
        return layout, BindGroup(layout, resources)
    except Exception:
        layout.release()
        raise


def _shader_module(ctx: Context, spv: bytes):
    return call("vkCreateShaderModule", vk.vkCreateShaderModule, ctx.device,
                vk.VkShaderModuleCreateInfo(codeSize=len(spv), pCode=spv), None)


class _Pipeline(Resource):
    bind_point = 0

    def _make_layout(self, ctx: Context, set_layouts: list[SetLayout], push_bytes: int):
        self.ctx, self.set_layouts = ctx, list(set_layouts)
        ranges = [vk.VkPushConstantRange(stageFlags=lib.VK_SHADER_STAGE_ALL, offset=0, size=push_bytes)] if push_bytes else []
        self.layout = call("vkCreatePipelineLayout", vk.vkCreatePipelineLayout, ctx.device, vk.VkPipelineLayoutCreateInfo(
            setLayoutCount=len(set_layouts), pSetLayouts=[s.handle for s in set_layouts] or None,
            pushConstantRangeCount=len(ranges), pPushConstantRanges=ranges or None), None)

    def _destroy(self):
        vk.vkDestroyPipeline(self.ctx.device, self.handle, None)
        vk.vkDestroyPipelineLayout(self.ctx.device, self.layout, None)


class ComputePipeline(_Pipeline):
    bind_point = lib.VK_PIPELINE_BIND_POINT_COMPUTE

    def __init__(self, ctx: Context, spv: bytes, set_layouts: list[SetLayout], push_bytes: int = 0):
        self._make_layout(ctx, set_layouts, push_bytes)
        module = _shader_module(ctx, spv)
        try:
            stage = vk.VkPipelineShaderStageCreateInfo(stage=lib.VK_SHADER_STAGE_COMPUTE_BIT, module=module, pName="main")
            self.handle = call("vkCreateComputePipelines", vk.vkCreateComputePipelines, ctx.device, ctx.pipeline_cache, 1,
                               [vk.VkComputePipelineCreateInfo(stage=stage, layout=self.layout)], None)[0]
        finally:
            vk.vkDestroyShaderModule(ctx.device, module, None)
        ctx._track(self)


# Per-attachment blending: 'none', 'over' (src·a + dst·(1−a), dst alpha kept), 'add'.
_BLEND_STATES = {
    "none": dict(blendEnable=0),
    "over": dict(blendEnable=1, srcColorBlendFactor=lib.VK_BLEND_FACTOR_SRC_ALPHA,
                 dstColorBlendFactor=lib.VK_BLEND_FACTOR_ONE_MINUS_SRC_ALPHA, colorBlendOp=lib.VK_BLEND_OP_ADD,
                 srcAlphaBlendFactor=lib.VK_BLEND_FACTOR_ZERO, dstAlphaBlendFactor=lib.VK_BLEND_FACTOR_ONE,
                 alphaBlendOp=lib.VK_BLEND_OP_ADD),
    "add": dict(blendEnable=1, srcColorBlendFactor=lib.VK_BLEND_FACTOR_ONE, dstColorBlendFactor=lib.VK_BLEND_FACTOR_ONE,
                colorBlendOp=lib.VK_BLEND_OP_ADD, srcAlphaBlendFactor=lib.VK_BLEND_FACTOR_ZERO,
                dstAlphaBlendFactor=lib.VK_BLEND_FACTOR_ONE, alphaBlendOp=lib.VK_BLEND_OP_ADD),
}
COMPARE = {"less": lib.VK_COMPARE_OP_LESS, "less_equal": lib.VK_COMPARE_OP_LESS_OR_EQUAL,
           "greater": lib.VK_COMPARE_OP_GREATER, "greater_equal": lib.VK_COMPARE_OP_GREATER_OR_EQUAL,
           "equal": lib.VK_COMPARE_OP_EQUAL, "always": lib.VK_COMPARE_OP_ALWAYS}
CULL = {"none": lib.VK_CULL_MODE_NONE, "back": lib.VK_CULL_MODE_BACK_BIT, "front": lib.VK_CULL_MODE_FRONT_BIT}


class GraphicsPipeline(_Pipeline):
    bind_point = lib.VK_PIPELINE_BIND_POINT_GRAPHICS

    def __init__(self, ctx: Context, vert_spv: bytes, frag_spv: bytes, set_layouts: list[SetLayout],
                 color_formats: list[str], depth_format: str | None = None, blend: list[str] | None = None,
                 depth_test: bool = True, depth_write: bool = True, depth_compare: str = "less",
                 cull: str = "back", push_bytes: int = 0, depth_clamp: bool = False):
        """depth_clamp: clamp instead of clipping at the near/far planes (needs the depthClamp
        feature), so a proxy volume reaching past the far plane still covers its pixels."""
        if depth_clamp and not ctx.info.has("depth_clamp"):
            raise UnsupportedError(f"{ctx.info.name} lacks the depthClamp feature")
        self._make_layout(ctx, set_layouts, push_bytes)
        vmod, fmod = _shader_module(ctx, vert_spv), _shader_module(ctx, frag_spv)
        blend = blend or ["none"] * len(color_formats)
        try:
            stages = [vk.VkPipelineShaderStageCreateInfo(stage=lib.VK_SHADER_STAGE_VERTEX_BIT, module=vmod, pName="main"),
                      vk.VkPipelineShaderStageCreateInfo(stage=lib.VK_SHADER_STAGE_FRAGMENT_BIT, module=fmod, pName="main")]
            atts = [vk.VkPipelineColorBlendAttachmentState(colorWriteMask=0xF, **_BLEND_STATES[b]) for b in blend]
            fmts = [FORMATS[f] for f in color_formats]
            rendering = vk.VkPipelineRenderingCreateInfo(
                sType=lib.VK_STRUCTURE_TYPE_PIPELINE_RENDERING_CREATE_INFO, colorAttachmentCount=len(fmts),
                pColorAttachmentFormats=fmts or None,
                depthAttachmentFormat=FORMATS[depth_format] if depth_format else lib.VK_FORMAT_UNDEFINED)
            dyn = [lib.VK_DYNAMIC_STATE_VIEWPORT, lib.VK_DYNAMIC_STATE_SCISSOR]
            info = vk.VkGraphicsPipelineCreateInfo(
                pNext=ffi.addressof(rendering), stageCount=2, pStages=stages,
                pVertexInputState=vk.VkPipelineVertexInputStateCreateInfo(),
                pInputAssemblyState=vk.VkPipelineInputAssemblyStateCreateInfo(
                    topology=lib.VK_PRIMITIVE_TOPOLOGY_TRIANGLE_LIST),
                pViewportState=vk.VkPipelineViewportStateCreateInfo(viewportCount=1, scissorCount=1),
                pRasterizationState=vk.VkPipelineRasterizationStateCreateInfo(
                    depthClampEnable=depth_clamp, polygonMode=lib.VK_POLYGON_MODE_FILL, cullMode=CULL[cull],
                    frontFace=lib.VK_FRONT_FACE_COUNTER_CLOCKWISE, lineWidth=1.0),
                pMultisampleState=vk.VkPipelineMultisampleStateCreateInfo(
                    rasterizationSamples=lib.VK_SAMPLE_COUNT_1_BIT),
                pDepthStencilState=vk.VkPipelineDepthStencilStateCreateInfo(
                    depthTestEnable=depth_test and depth_format is not None,
                    depthWriteEnable=depth_write and depth_format is not None,
                    depthCompareOp=COMPARE[depth_compare]),
                pColorBlendState=vk.VkPipelineColorBlendStateCreateInfo(attachmentCount=len(atts),
                                                                        pAttachments=atts or None),
                pDynamicState=vk.VkPipelineDynamicStateCreateInfo(dynamicStateCount=len(dyn), pDynamicStates=dyn),
                layout=self.layout)
            self.handle = call("vkCreateGraphicsPipelines", vk.vkCreateGraphicsPipelines, ctx.device, ctx.pipeline_cache, 1,
                               [info], None)[0]
        finally:
            vk.vkDestroyShaderModule(ctx.device, vmod, None)
            vk.vkDestroyShaderModule(ctx.device, fmod, None)
        ctx._track(self)
