"""Who may do what: anonymous users nothing, engineers (logged in) read, admins write."""

from rest_framework.permissions import SAFE_METHODS, BasePermission


class EngineerReadAdminWrite(BasePermission):
    """Logged-in users read; only staff users write, upload and start analyses."""

    message = "Log in to read; only administrators may change data or start analyses."

    def has_permission(self, request, view) -> bool:
        user = request.user
        if not (user and user.is_authenticated):
            return False
        if request.method in SAFE_METHODS:
            return True
        return bool(user.is_staff)
