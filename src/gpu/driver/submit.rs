//! Command recording and submission: a pool, one primary command buffer, a fence; `submit_and_wait`
//! runs it to completion (with a timeout, so a hung GPU is an error, not a hang), and `restart`
//! records it again, so a renderer that keeps one allocates nothing per frame.

use super::Device;
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use std::sync::Arc;

pub struct Commands {
    device: Arc<Device>,
    pool: vk::CommandPool,
    pub cmd: vk::CommandBuffer,
    fence: vk::Fence,
    submitted: bool,
}

/// How long one submission may take before it is reported as a hang.
const TIMEOUT_NS: u64 = 120_000_000_000;

impl Commands {
    pub fn new(device: &Arc<Device>) -> Result<Commands, GpuError> {
        let info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(device.queue_family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        let pool = unsafe { device.raw.create_command_pool(&info, None) }.vk("vkCreateCommandPool")?;
        let mut c = Commands {
            device: device.clone(),
            pool,
            cmd: vk::CommandBuffer::null(),
            fence: vk::Fence::null(),
            submitted: false,
        };
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        c.cmd = unsafe { device.raw.allocate_command_buffers(&alloc) }.vk("vkAllocateCommandBuffers")?[0];
        c.fence = unsafe { device.raw.create_fence(&vk::FenceCreateInfo::default(), None) }.vk("vkCreateFence")?;
        let begin = vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        unsafe { device.raw.begin_command_buffer(c.cmd, &begin) }.vk("vkBeginCommandBuffer")?;
        Ok(c)
    }

    /// Ends recording, submits, waits.
    pub fn submit_and_wait(&mut self) -> Result<(), GpuError> {
        let d = &self.device.raw;
        unsafe { d.end_command_buffer(self.cmd) }.vk("vkEndCommandBuffer")?;
        let cmds = [self.cmd];
        let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
        {
            let queue = self.device.queue.lock().unwrap_or_else(|p| p.into_inner());
            unsafe { d.queue_submit(*queue, &submit, self.fence) }.vk("vkQueueSubmit")?;
        }
        self.submitted = true;
        match unsafe { d.wait_for_fences(&[self.fence], true, TIMEOUT_NS) } {
            Ok(()) => {
                self.submitted = false;
                Ok(())
            }
            Err(vk::Result::TIMEOUT) => Err(GpuError::Unsupported("the GPU did not finish within 120 s".into())),
            Err(e) => Err(e).vk("vkWaitForFences"),
        }
    }
}

impl Commands {
    /// Begins recording the command buffer again, after its last submission finished.
    pub fn restart(&mut self) -> Result<(), GpuError> {
        let d = &self.device.raw;
        if self.submitted {
            // The last wait failed: the buffer may still be in flight.
            return Err(GpuError::Unsupported("the previous submission did not finish".into()));
        }
        unsafe {
            d.reset_fences(&[self.fence]).vk("vkResetFences")?;
            d.reset_command_buffer(self.cmd, vk::CommandBufferResetFlags::empty()).vk("vkResetCommandBuffer")?;
            let begin = vk::CommandBufferBeginInfo::default().flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
            d.begin_command_buffer(self.cmd, &begin).vk("vkBeginCommandBuffer")?;
        }
        Ok(())
    }
}

impl Drop for Commands {
    fn drop(&mut self) {
        unsafe {
            // If a submission is in flight (an error path), let it finish before freeing.
            if self.submitted {
                let _ = self.device.raw.wait_for_fences(&[self.fence], true, TIMEOUT_NS);
            }
            self.device.raw.destroy_fence(self.fence, None);
            self.device.raw.destroy_command_pool(self.pool, None);
        }
    }
}
